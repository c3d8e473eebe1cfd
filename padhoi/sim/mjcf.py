"""The 15-body PD humanoid as MJCF, generated from ``padhoi/body/constants.py``.

Bodies, parents and offsets come from the constants (AMP humanoid lineage); geoms and densities
follow the AMP humanoid (total ≈ 55 kg). Every 3-DoF joint (abdomen, neck, shoulders, hips,
ankles, and knees when ``knee_dof=3``) is **three nested hinges y→x→z** (intrinsic YXZ Euler, see
``BALL_HINGE_ORDER``),
not a MuJoCo ``ball`` joint: MuJoCo position actuators cannot drive ball joints (their actuator
length is undefined), so a ball-joint PD would need Python torques every 120 Hz substep, which
rules out stepping in C. Hinges get native position actuators with implicit damping (implicitfast).
Elbows (and knees when ``knee_dof=1``) are hinges about local +Y. Hands are welded to the lower
arms (no wrist joint) and carry a high-friction palm box (or sphere).

Frames: Z-up, rest pose standing facing +X, left = +Y, all joint angles 0. Actions are
normalised PD-target offsets from that default pose: ``ctrl = q_default + scale ⊙ a`` with
``scale = action_scale · half joint range``; MuJoCo clamps ctrl to the joint range.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from padhoi.body.constants import (
    HUMANOID_BODY_NAMES,
    HUMANOID_JOINT_TYPES,
    HUMANOID_OFFSETS,
    HUMANOID_PARENTS,
    HUMANOID_STANDING_PELVIS_HEIGHT,
)
from padhoi.sim.configuration_sim import SimConfig

# joint group (for gains) of the joint connecting each body to its parent
BODY_JOINT_GROUP: dict[str, str] = {
    "torso": "abdomen",
    "head": "neck",
    "right_upper_arm": "shoulder",
    "left_upper_arm": "shoulder",
    "right_lower_arm": "elbow",
    "left_lower_arm": "elbow",
    "right_thigh": "hip",
    "left_thigh": "hip",
    "right_shin": "knee",
    "left_shin": "knee",
    "right_foot": "ankle",
    "left_foot": "ankle",
}
# joint limits in degrees per axis (x, y, z) for 3-DoF joints, (y,) for hinges (AMP humanoid values)
JOINT_LIMITS_DEG: dict[str, tuple[tuple[float, float], ...]] = {
    "torso": ((-60, 60), (-60, 90), (-50, 50)),
    "head": ((-50, 50), (-40, 60), (-45, 45)),
    "right_upper_arm": ((-180, 45), (-180, 60), (-90, 90)),
    "left_upper_arm": ((-45, 180), (-180, 60), (-90, 90)),
    "right_lower_arm": ((-160, 0),),
    "left_lower_arm": ((-160, 0),),
    "right_thigh": ((-60, 15), (-140, 60), (-60, 35)),
    "left_thigh": ((-15, 60), (-140, 60), (-35, 60)),
    "right_shin_3": ((-15, 15), (0, 160), (-15, 15)),
    "left_shin_3": ((-15, 15), (0, 160), (-15, 15)),
    "right_shin_1": ((0, 160),),
    "left_shin_1": ((0, 160),),
    "right_foot": ((-30, 30), (-55, 55), (-40, 40)),
    "left_foot": ((-30, 30), (-55, 55), (-40, 40)),
}

# AMP densities scaled so the total mass is ≈ 58.6 kg (AMP's 48.8 kg is light for an adult)
DENSITY_SCALE = 1.2
# nested hinge order of every 3-DoF joint: R = Ry·Rx·Rz (intrinsic "YXZ"). Its gimbal singularity is at
# |x| = 90° (e.g. arm straight out sideways), which abdomen/neck/hips/knees/ankles never reach; the
# x-y-z order would be singular at 90° hip/knee flexion (sitting) and arms held forward (carrying).
BALL_HINGE_ORDER = "yxz"
# hand contact: torsional friction so a box squeezed between two palms does not spin about the palm axis
HAND_CONDIM = 4  # normal + 2 tangential + torsional
HAND_SOLIMP = "0.9 0.95 0.001"
HAND_TORSIONAL_FRICTION = 0.02  # metres (torsional friction coefficient × patch radius)
HAND_ROLLING_FRICTION = 0.001
_HAND_BOX_HALF = (0.045, 0.025, 0.06)  # metres (forward, palm half thickness, along the arm)
# palm centre below the wrist, shifted toward the body midline (palms face inward in the rest pose) so
# the palm face protrudes 5 mm beyond the forearm capsule (r = 0.04 m): boxes are held by the palms
_HAND_BOX_POS = {"left_hand": (0.0, -0.02, -0.045), "right_hand": (0.0, 0.02, -0.045)}


def _geoms(body: str, cfg: SimConfig) -> list[str]:
    """MJCF geom elements of one body (AMP humanoid shapes; densities × ``DENSITY_SCALE``, kg/m³)."""
    return [
        re.sub(r'density="([0-9.]+)"', lambda m: f'density="{float(m.group(1)) * DENSITY_SCALE:g}"', g)
        for g in _geoms_amp(body, cfg)
    ]


def _geoms_amp(body: str, cfg: SimConfig) -> list[str]:
    cap = 'type="capsule"'
    if body == "pelvis":
        return [
            '<geom name="pelvis" type="sphere" pos="0 0 0.07" size="0.09" density="2226"/>',
            '<geom name="upper_waist" type="sphere" pos="0 0 0.205" size="0.07" density="2226"/>',
        ]
    if body == "torso":
        return [
            '<geom name="torso" type="sphere" pos="0 0 0.12" size="0.11" density="1794"/>',
            f'<geom name="right_clavicle" {cap} fromto="-0.0060125 -0.0457775 0.2287955 -0.016835 -0.128177 0.2376182" size="0.045" density="1100"/>',
            f'<geom name="left_clavicle" {cap} fromto="-0.0060125 0.0457775 0.2287955 -0.016835 0.128177 0.2376182" size="0.045" density="1100"/>',
        ]
    if body == "head":
        return ['<geom name="head" type="sphere" pos="0 0 0.175" size="0.095" density="1081"/>']
    if body.endswith("upper_arm"):
        return [f'<geom name="{body}" {cap} fromto="0 0 -0.05 0 0 -0.23" size="0.045" density="982"/>']
    if body.endswith("lower_arm"):
        return [f'<geom name="{body}" {cap} fromto="0 0 -0.0525 0 0 -0.1875" size="0.04" density="1056"/>']
    if body.endswith("hand"):
        fr = f'friction="{cfg.hand_friction} {HAND_TORSIONAL_FRICTION} {HAND_ROLLING_FRICTION}" condim="{HAND_CONDIM}" solimp="{HAND_SOLIMP}"'
        if cfg.hand_shape == "box":
            hx, hy, hz = _HAND_BOX_HALF
            px, py, pz = _HAND_BOX_POS[body]
            return [
                f'<geom name="{body}" type="box" pos="{px} {py} {pz}" size="{hx} {hy} {hz}" density="1100" {fr}/>'
            ]
        return [f'<geom name="{body}" type="sphere" size="0.04" density="1865" {fr}/>']
    if body.endswith("thigh"):
        return [f'<geom name="{body}" {cap} fromto="0 0 -0.06 0 0 -0.36" size="0.055" density="1269"/>']
    if body.endswith("shin"):
        return [f'<geom name="{body}" {cap} fromto="0 0 -0.045 0 0 -0.355" size="0.05" density="1014"/>']
    if body.endswith("foot"):
        return [
            f'<geom name="{body}" type="box" pos="0.045 0 -0.0225" size="0.0885 0.045 0.0275" density="1141" '
            f'friction="{cfg.foot_friction} 0.005 0.0001"/>'
        ]
    raise ValueError(f"no geoms defined for body {body!r}")


def _joint_spec(
    body: str, cfg: SimConfig
) -> list[tuple[str, tuple[float, float, float], tuple[float, float]]]:
    """(joint name, axis, range in degrees) of the joints connecting ``body`` to its parent."""
    jtype = HUMANOID_JOINT_TYPES[HUMANOID_BODY_NAMES.index(body)]
    if jtype in ("free", "fixed"):
        return []
    key = body
    if body.endswith("shin"):
        key = f"{body}_{cfg.knee_dof}"
        jtype = "ball" if cfg.knee_dof == 3 else "hinge"
    limits = JOINT_LIMITS_DEG[key]
    if jtype == "hinge":
        return [(body, (0.0, 1.0, 0.0), limits[0])]
    axes = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
    lim = dict(zip("xyz", limits, strict=False))
    return [(f"{body}_{a}", axes[a], lim[a]) for a in BALL_HINGE_ORDER]


@dataclass
class HumanoidSpec:
    """Joint/actuator layout of the generated humanoid (independent of any compiled model)."""

    joint_names: list[str]  # actuated hinge joints in MJCF order
    joint_body: list[str]  # body each joint belongs to
    joint_group: list[str]  # gain group per joint
    joint_range: np.ndarray  # (A, 2) radians
    kp: np.ndarray  # (A,)
    kd: np.ndarray
    torque_limit: np.ndarray
    default_pose: np.ndarray = field(default=None)  # (A,) radians, PD target at zero action

    @property
    def num_actions(self) -> int:
        return len(self.joint_names)

    def limit_excess(self, joint_pos: np.ndarray) -> np.ndarray:
        """(..., A) how far joint angles ``joint_pos (..., A)`` lie outside the joint ranges, rad (0 inside)."""
        lo, hi = self.joint_range[:, 0], self.joint_range[:, 1]
        return np.maximum(np.maximum(lo - joint_pos, joint_pos - hi), 0.0)

    def action_scale(self, action_scale: float) -> np.ndarray:
        """(A,) radians per unit action: action_scale × half range."""
        return action_scale * 0.5 * (self.joint_range[:, 1] - self.joint_range[:, 0])

    def actions_to_ctrl(self, actions: np.ndarray, action_scale: float) -> np.ndarray:
        """(..., A) normalised actions -> (..., A) PD targets (rad), clipped to the joint range."""
        target = self.default_pose + self.action_scale(action_scale) * np.asarray(actions)
        return np.clip(target, self.joint_range[:, 0], self.joint_range[:, 1])


def humanoid_spec(cfg: SimConfig) -> HumanoidSpec:
    names, bodies, groups, ranges, kp, kd, tmax = [], [], [], [], [], [], []
    for body in HUMANOID_BODY_NAMES:
        for jname, _axis, lim in _joint_spec(body, cfg):
            group = BODY_JOINT_GROUP[body]
            g = getattr(cfg.gains, group)
            names.append(jname)
            bodies.append(body)
            groups.append(group)
            ranges.append(np.deg2rad(lim))
            kp.append(g[0])
            kd.append(g[1])
            tmax.append(g[2])
    rng = np.asarray(ranges, float)
    return HumanoidSpec(
        joint_names=names,
        joint_body=bodies,
        joint_group=groups,
        joint_range=rng,
        kp=np.asarray(kp),
        kd=np.asarray(kd),
        torque_limit=np.asarray(tmax),
        default_pose=np.clip(np.zeros(len(names)), rng[:, 0], rng[:, 1]),
    )


def humanoid_body_xml(cfg: SimConfig, pelvis_height: float = HUMANOID_STANDING_PELVIS_HEIGHT) -> str:
    """The humanoid's ``<body>`` tree (to be placed in ``<worldbody>``)."""
    children: dict[int, list[int]] = {i: [] for i in range(len(HUMANOID_BODY_NAMES))}
    for i, p in enumerate(HUMANOID_PARENTS):
        if p >= 0:
            children[p].append(i)

    def emit(i: int, depth: int) -> list[str]:
        body = HUMANOID_BODY_NAMES[i]
        pad = "  " * depth
        pos = (0.0, 0.0, pelvis_height) if i == 0 else HUMANOID_OFFSETS[i]
        out = [f'{pad}<body name="{body}" pos="{pos[0]:.6f} {pos[1]:.6f} {pos[2]:.6f}">']
        if i == 0:
            out.append(f'{pad}  <freejoint name="root"/>')
        for jname, axis, lim in _joint_spec(body, cfg):
            g = getattr(cfg.gains, BODY_JOINT_GROUP[body])
            out.append(
                f'{pad}  <joint name="{jname}" type="hinge" axis="{axis[0]:g} {axis[1]:g} {axis[2]:g}" '
                f'range="{lim[0]:g} {lim[1]:g}" damping="{g[1]:g}" armature="{cfg.armature:g}"/>'
            )
        out += [f"{pad}  {g}" for g in _geoms(body, cfg)]
        for c in children[i]:
            out += emit(c, depth + 1)
        out.append(f"{pad}</body>")
        return out

    return "\n".join(emit(0, 2))


def humanoid_actuator_xml(cfg: SimConfig) -> str:
    spec = humanoid_spec(cfg)
    lines = []
    for j, name in enumerate(spec.joint_names):
        lo, hi = np.rad2deg(spec.joint_range[j])
        lines.append(
            f'    <position name="{name}" joint="{name}" kp="{spec.kp[j]:g}" ctrlrange="{lo:g} {hi:g}" '
            f'forcerange="{-spec.torque_limit[j]:g} {spec.torque_limit[j]:g}"/>'
        )
    return "\n".join(lines)


def mjcf_header(cfg: SimConfig, model_name: str = "padhoi_humanoid") -> str:
    """``<mujoco>`` preamble: options, defaults (contact filtering), assets for rendering."""
    human_aff = 3 if cfg.self_collision else 2
    return f"""<mujoco model="{model_name}">
  <compiler angle="degree" inertiafromgeom="true" autolimits="true"/>
  <option timestep="{cfg.physics_dt:.10g}" integrator="{cfg.integrator}" iterations="{cfg.solver_iterations}" ls_iterations="10"/>
  <size memory="4M"/>
  <visual><global offwidth="1280" offheight="960"/><quality shadowsize="0"/></visual>
  <default>
    <geom contype="1" conaffinity="{human_aff}" condim="3" friction="1.0 0.005 0.0001" rgba="0.75 0.6 0.5 1"/>
    <position ctrllimited="true" forcelimited="true"/>
    <default class="env"><geom contype="3" conaffinity="3" rgba="0.35 0.55 0.8 1"/></default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.82" rgb2="0.62 0.62 0.62" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.7 0.8 0.95" rgb2="0.95 0.95 0.95" width="64" height="64"/>
  </asset>"""


def floor_xml(cfg: SimConfig) -> str:
    return (
        f'    <geom name="floor" class="env" type="plane" size="0 0 0.1" material="grid" rgba="1 1 1 1" '
        f'friction="{cfg.floor_friction} 0.005 0.0001"/>\n'
        '    <light name="sun" directional="true" pos="0 0 5" dir="-0.3 -0.3 -1" diffuse="0.8 0.8 0.8" castshadow="false"/>'
    )


def humanoid_mjcf(cfg: SimConfig | None = None) -> str:
    """Complete MJCF of the humanoid alone on a floor."""
    cfg = cfg or SimConfig()
    return "\n".join(
        [
            mjcf_header(cfg),
            "  <worldbody>",
            floor_xml(cfg),
            humanoid_body_xml(cfg),
            "  </worldbody>",
            "  <actuator>",
            humanoid_actuator_xml(cfg),
            "  </actuator>",
            "</mujoco>",
        ]
    )


__all__ = [
    "HumanoidSpec",
    "humanoid_spec",
    "humanoid_mjcf",
    "humanoid_body_xml",
    "humanoid_actuator_xml",
    "mjcf_header",
    "floor_xml",
    "JOINT_LIMITS_DEG",
    "BODY_JOINT_GROUP",
    "BALL_HINGE_ORDER",
]
