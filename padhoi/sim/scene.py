"""MuJoCo scenes: the humanoid plus one object (free for carry, static for sit/climb).

World layout per episode: the object starts at the world xy origin (random yaw), the humanoid at
a sampled distance/heading around it, the carry goal at a sampled distance around the box's
start. Everything the policy sees is in the humanoid's heading frame, so this loses nothing.

One compiled :class:`Scene` (own ``MjModel`` copy + ``MjData``) per env and object: per-episode
mass/friction randomisation writes into that env's private model fields.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from padhoi.body.constants import HUMANOID_BODY_NAMES, HUMANOID_STANDING_PELVIS_HEIGHT
from padhoi.geometry.rotations import heading_angle, quat_mul, quat_rotate, quat_to_matrix, yaw_quat
from padhoi.sim.configuration_sim import SimConfig, TaskConfig
from padhoi.sim.mjcf import (
    HumanoidSpec,
    floor_xml,
    humanoid_actuator_xml,
    humanoid_body_xml,
    humanoid_spec,
    mjcf_header,
)

NUM_BODIES = len(HUMANOID_BODY_NAMES)
LEFT_HAND_GEOM, RIGHT_HAND_GEOM = "left_hand", "right_hand"
FOOT_GEOMS = ("left_foot", "right_foot")
SEAT_PELVIS_CLEARANCE = 0.08  # metres: pelvis origin above the seat surface when sitting
BOX_CORNER_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
"""(8, 3) ±1 signs of a box's corners (multiply by half extents)."""
DIVERGENCE_WARNINGS = tuple(
    int(w)
    for w in (
        mujoco.mjtWarning.mjWARN_BADQPOS,
        mujoco.mjtWarning.mjWARN_BADQVEL,
        mujoco.mjtWarning.mjWARN_BADQACC,
    )
)
"""MuJoCo warnings raised when it resets diverged data (BADQPOS/BADQVEL/BADQACC)."""


def route_mujoco_warnings() -> None:
    """Send MuJoCo's warnings to the ``padhoi.sim.mujoco`` logger instead of its default handler, which appends
    them to ``MUJOCO_LOG.TXT`` in the working folder where no output mentions them. Each kind of warning is logged
    on its 1st, 10th, 100th, ... occurrence; per-episode divergence counts are already in the episode figures
    (``DIVERGENCE_WARNINGS``, read from each env's ``data.warning`` counters)."""
    import collections
    import logging

    log = logging.getLogger("padhoi.sim.mujoco")
    seen: collections.Counter[str] = collections.Counter()

    def handler(message: str) -> None:
        kind = message.split(" at ")[0].split(".")[0].strip()[:80]
        seen[kind] += 1
        n = seen[kind]
        if str(n).rstrip("0") == "1":  # 1st, 10th, 100th, ...
            log.warning(
                "MuJoCo: %s (%d so far; counted per episode in the episode figures)", message.strip(), n
            )

    mujoco.set_mju_user_warning(handler)


route_mujoco_warnings()


def diverged(data: mujoco.MjData) -> bool:
    """Has MuJoCo reset this data after a diverged step since the last ``mj_resetData``?"""
    counts = data.warning.number  # one read of all counters (per-item access costs ~1 µs each)
    return bool(sum(counts[w] for w in DIVERGENCE_WARNINGS) > 0)


# geom classes for contact classification
GC_BODY, GC_LHAND, GC_RHAND, GC_FOOT, GC_OBJECT, GC_FLOOR = 0, 1, 2, 3, 4, 5


def _get(obj: Any, name: str, default: Any = None) -> Any:
    if isinstance(obj, dict):
        return obj.get(name, default)
    return getattr(obj, name, default)


@dataclass
class SceneObject:
    """An object as the simulator needs it (object frame: origin = AABB centre, Z-up, metres).

    ``primitives``: list of ``{"type": "box", "center": (3,), "half_extents": (3,), "quat": (4,) wxyz}``.
    """

    object_id: str
    family: str
    primitives: list[dict[str, Any]]
    extents: np.ndarray
    mass_kg: float = 3.0
    friction: float = 0.8
    split: str = "seen"  # the object library's split: "seen" | "unseen" (held out from training data)

    def __post_init__(self) -> None:
        self.extents = np.asarray(self.extents, float).reshape(3)
        if not self.primitives:
            raise ValueError(
                f"object {self.object_id!r} has no primitives; the simulator needs oriented boxes"
            )
        for i, p in enumerate(self.primitives):
            if p.get("type", "box") != "box":
                raise ValueError(
                    f"object {self.object_id!r} primitive {i}: only type 'box' is supported, got {p.get('type')!r}"
                )
        if self.mass_kg <= 0:
            raise ValueError(f"object {self.object_id!r}: mass_kg must be > 0, got {self.mass_kg}")

    @classmethod
    def from_asset(cls, asset: Any) -> SceneObject:
        """From a ``padhoi.objects`` ``ObjectAsset`` (or a catalog.json entry dict)."""
        prims = []
        for p in _get(asset, "primitives"):
            prims.append(
                {
                    "type": _get(p, "type", "box"),
                    "center": np.asarray(_get(p, "center"), float).tolist(),
                    "half_extents": np.asarray(_get(p, "half_extents"), float).tolist(),
                    "quat": np.asarray(_get(p, "quat", [1.0, 0.0, 0.0, 0.0]), float).tolist(),
                }
            )
        return cls(
            object_id=str(_get(asset, "object_id", _get(asset, "id", "object"))),
            family=str(_get(asset, "family", "box")),
            primitives=prims,
            extents=np.asarray(_get(asset, "extents"), float),
            mass_kg=float(_get(asset, "mass_kg", 3.0) or 3.0),
            friction=float(_get(asset, "friction", 0.8) or 0.8),
            split=str(_get(asset, "split", "seen") or "seen"),
        )

    def primitive_corners(self) -> np.ndarray:
        """(P, 8, 3) corners of each box primitive in the object frame."""
        return np.asarray(
            [
                quat_rotate(
                    np.broadcast_to(np.asarray(p["quat"], float), (8, 4)),
                    BOX_CORNER_SIGNS * np.asarray(p["half_extents"], float),
                )
                + np.asarray(p["center"], float)
                for p in self.primitives
            ]
        )

    def primitive_aabbs(self) -> np.ndarray:
        """(P, 2, 3) [min, max] of each primitive's corners in the object frame."""
        corners = self.primitive_corners()
        return np.stack([corners.min(1), corners.max(1)], 1)

    def corners(self) -> np.ndarray:
        """(8, 3) corners of the object-frame bounding box (``±extents/2``)."""
        return BOX_CORNER_SIGNS * self.extents / 2

    def top_height(self) -> float:
        """Height of the highest surface above the object's bottom, metres (climb target)."""
        return float(self.extents[2])

    def seat_aabb(self) -> np.ndarray:
        """(2, 3) object-frame [min, max] of the seat: the widest horizontal primitive below the object's top."""
        boxes = self.primitive_aabbs()
        area = (boxes[:, 1, 0] - boxes[:, 0, 0]) * (boxes[:, 1, 1] - boxes[:, 0, 1])
        low_enough = boxes[:, 1, 2] < self.extents[2] / 2 - 1e-6  # not the top of a backrest
        cand = np.where(low_enough & (area > 0.6 * area.max()), area, -1.0)
        return boxes[int(np.argmax(cand if cand.max() > 0 else area))]

    def seat_point(self) -> np.ndarray:
        """(3,) object-frame point of the seat surface: top centre of :meth:`seat_aabb`."""
        box = self.seat_aabb()
        centre = box.mean(0)
        return np.array([centre[0], centre[1], box[1, 2]])

    def volume(self) -> float:
        return float(sum(8 * np.prod(p["half_extents"]) for p in self.primitives))

    def params(self) -> dict[str, Any]:
        return {
            "object_id": self.object_id,
            "family": self.family,
            "extents": self.extents.tolist(),
            "mass_kg": self.mass_kg,
            "friction": self.friction,
            "primitives": self.primitives,
        }


def box_object(
    size: tuple[float, float, float],
    mass_kg: float = 3.0,
    friction: float = 0.8,
    object_id: str = "box",
    family: str = "box",
) -> SceneObject:
    """A single-box object of full edge lengths ``size`` (m)."""
    half = (np.asarray(size, float) / 2).tolist()
    return SceneObject(
        object_id,
        family,
        [{"type": "box", "center": [0, 0, 0], "half_extents": half, "quat": [1, 0, 0, 0]}],
        np.asarray(size, float),
        mass_kg,
        friction,
    )


def object_body_xml(obj: SceneObject, fixed: bool) -> str:
    """``<body name="object">`` with one box geom per primitive (density sets the catalog mass)."""
    density = obj.mass_kg / max(obj.volume(), 1e-9)
    lines = [f'    <body name="object" pos="0 0 {obj.extents[2] / 2:.6f}">']
    if not fixed:
        lines.append('      <freejoint name="object_root"/>')
    for i, p in enumerate(obj.primitives):
        c, h, q = p["center"], p["half_extents"], p["quat"]
        lines.append(
            f'      <geom name="object_{i}" class="env" type="box" pos="{c[0]:.6f} {c[1]:.6f} {c[2]:.6f}" '
            f'size="{h[0]:.6f} {h[1]:.6f} {h[2]:.6f}" quat="{q[0]:.6f} {q[1]:.6f} {q[2]:.6f} {q[3]:.6f}" '
            f'density="{density:.6g}" friction="{obj.friction:g} 0.01 0.001" condim="4" rgba="0.8 0.55 0.3 1"/>'
        )
    lines.append("    </body>")
    return "\n".join(lines)


# bodies whose geoms are all GC_BODY (no hand, no foot geom): their floor contacts end an episode as a fall
FALL_BODIES: tuple[str, ...] = tuple(n for n in HUMANOID_BODY_NAMES if not n.endswith(("_hand", "_foot")))


def state_sensor_xml(cfg: SimConfig, with_object: bool) -> str:
    """``<sensor>`` block that puts everything the batched env reads into ``d.sensordata``.

    Order (names ``s_*``; addresses are read back from the model by :class:`SensorLayout`):
    15 × framepos, framequat (wxyz), framelinvel, frameangvel of the humanoid bodies (xbody frame,
    world axes); jointpos, jointvel per actuated joint; then, with an object, its xbody
    framepos/framequat/framelinvel/frameangvel and one MuJoCo ``contact`` sensor per hand (hand geom
    vs the object body) with ``data="found dist" reduce="mindist"``; finally one such contact sensor
    per :data:`FALL_BODIES` body vs the floor. A flag is ``found > 0 and dist <= 0`` (the same rule
    as :func:`contact_flags`). All of them are stage POS/VEL sensors, computed in ``mj_step1`` (and
    ``mj_forward``) after collision, so they describe the current state; the batched env therefore
    disables sensors for the other substeps (``mjDSBL_SENSOR``) and pays for them once per control
    step. Actuator forces (stage ACC) are read from ``d.actuator_force`` instead."""
    spec = humanoid_spec(cfg)
    lines = ["  <sensor>"]
    for kind in ("framepos", "framequat", "framelinvel", "frameangvel"):
        for b in HUMANOID_BODY_NAMES:
            lines.append(f'    <{kind} name="s_{kind}_{b}" objtype="xbody" objname="{b}"/>')
    for kind in ("jointpos", "jointvel"):
        for j in spec.joint_names:
            lines.append(f'    <{kind} name="s_{kind}_{j}" joint="{j}"/>')
    contact = 'data="found dist" reduce="mindist" num="1"'
    if with_object:
        for kind in ("framepos", "framequat", "framelinvel", "frameangvel"):
            lines.append(f'    <{kind} name="s_{kind}_object" objtype="xbody" objname="object"/>')
        for h in (LEFT_HAND_GEOM, RIGHT_HAND_GEOM):
            lines.append(f'    <contact name="s_contact_{h}" geom1="{h}" body2="object" {contact}/>')
    for b in FALL_BODIES:
        lines.append(f'    <contact name="s_floor_{b}" body1="{b}" geom2="floor" {contact}/>')
    lines.append("  </sensor>")
    return "\n".join(lines)


def scene_mjcf(
    cfg: SimConfig,
    obj: SceneObject | None = None,
    fixed: bool = False,
    pin_root: bool = False,
    sensors: bool = True,
) -> str:
    """Complete MJCF: floor + humanoid + optional object (free joint unless ``fixed``).

    ``pin_root`` welds the pelvis to the world (diagnostics and grasp tests only, never data);
    ``sensors`` adds the state sensors of :func:`state_sensor_xml` (the batched env needs them)."""
    parts = [mjcf_header(cfg, "padhoi_scene"), "  <worldbody>", floor_xml(cfg), humanoid_body_xml(cfg)]
    if obj is not None:
        parts.append(object_body_xml(obj, fixed))
    parts.append("  </worldbody>")
    if pin_root:
        parts.append('  <equality><weld name="pin_root" body1="pelvis"/></equality>')
    parts += ["  <actuator>", humanoid_actuator_xml(cfg), "  </actuator>"]
    if sensors:
        parts.append(state_sensor_xml(cfg, obj is not None))
    parts.append("</mujoco>")
    return "\n".join(parts)


_MODEL_CACHE: dict[tuple[str, str], mujoco.MjModel] = {}


def compile_scene_model(
    cfg: SimConfig, obj: SceneObject | None, fixed: bool, pin_root: bool = False, sensors: bool = True
) -> mujoco.MjModel:
    """Compiled model (cached per MJCF text); callers get a private copy they may edit."""
    xml = scene_mjcf(cfg, obj, fixed, pin_root, sensors)
    key = (obj.object_id if obj else "", xml)
    if key not in _MODEL_CACHE:
        _MODEL_CACHE[key] = mujoco.MjModel.from_xml_string(xml)
    return _MODEL_CACHE[key].__copy__()


def _sensor_block(m: mujoco.MjModel, names: list[str], dim: int) -> slice:
    """Column range of consecutive ``dim``-wide sensors ``names`` in ``sensordata``."""
    adr = [int(m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, n)]) for n in names]
    if any(a != adr[0] + k * dim for k, a in enumerate(adr)):
        raise RuntimeError(
            f"state sensors {names[0]}.. are not contiguous; state_sensor_xml and SensorLayout disagree"
        )
    return slice(adr[0], adr[0] + dim * len(names))


def _contact_adr(m: mujoco.MjModel, names: list[str]) -> tuple[int, ...]:
    """``sensordata`` address of each contact sensor's ``found`` value (``dist`` follows it)."""
    return tuple(int(m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, n)]) for n in names)


@dataclass(frozen=True)
class SensorLayout:
    """Where the :func:`state_sensor_xml` quantities sit in ``d.sensordata`` (columns; world frame, SI).

    ``body_*`` cover 15 bodies (×3, or ×4 wxyz for quats) in ``HUMANOID_BODY_NAMES`` order,
    ``joint_pos/joint_vel`` the A actuated joints; ``obj_*`` are None without an object.
    ``hand_contact`` / ``floor_contact``: address of each contact sensor's ``found`` (``dist`` = +1).
    """

    nsensordata: int
    body_pos: slice
    body_quat: slice
    body_linvel: slice
    body_angvel: slice
    joint_pos: slice
    joint_vel: slice
    obj_pos: slice | None
    obj_quat: slice | None
    obj_linvel: slice | None
    obj_angvel: slice | None
    hand_contact: tuple[int, ...]  # [left, right] or () without an object
    floor_contact: tuple[int, ...]  # one per FALL_BODIES body

    @classmethod
    def from_model(cls, m: mujoco.MjModel, joint_names: list[str]) -> SensorLayout:
        bodies = list(HUMANOID_BODY_NAMES)
        with_obj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "s_framepos_object") >= 0
        blk = {
            k: _sensor_block(m, [f"s_{k}_{b}" for b in bodies], 4 if k == "framequat" else 3)
            for k in ("framepos", "framequat", "framelinvel", "frameangvel")
        }
        jb = {k: _sensor_block(m, [f"s_{k}_{j}" for j in joint_names], 1) for k in ("jointpos", "jointvel")}
        ob = {
            k: _sensor_block(m, [f"s_{k}_object"], 4 if k == "framequat" else 3) if with_obj else None
            for k in ("framepos", "framequat", "framelinvel", "frameangvel")
        }
        return cls(
            nsensordata=int(m.nsensordata),
            body_pos=blk["framepos"],
            body_quat=blk["framequat"],
            body_linvel=blk["framelinvel"],
            body_angvel=blk["frameangvel"],
            joint_pos=jb["jointpos"],
            joint_vel=jb["jointvel"],
            obj_pos=ob["framepos"],
            obj_quat=ob["framequat"],
            obj_linvel=ob["framelinvel"],
            obj_angvel=ob["frameangvel"],
            hand_contact=_contact_adr(m, [f"s_contact_{h}" for h in (LEFT_HAND_GEOM, RIGHT_HAND_GEOM)])
            if with_obj
            else (),
            floor_contact=_contact_adr(m, [f"s_floor_{b}" for b in FALL_BODIES]),
        )

    def flags(self, sensordata: np.ndarray) -> np.ndarray:
        """(..., nsensordata) -> (..., 3) bool [left hand–object, right hand–object, fall body–floor]."""
        s = np.asarray(sensordata)
        out = np.zeros(s.shape[:-1] + (3,), bool)

        def touching(adr: tuple[int, ...]) -> np.ndarray:
            a = np.asarray(adr)
            return (s[..., a] > 0) & (s[..., a + 1] <= 0.0)

        if self.hand_contact:
            out[..., :2] = touching(self.hand_contact)
        out[..., 2] = touching(self.floor_contact).any(-1)
        return out


@dataclass
class EpisodeLayout:
    """Sampled start of one episode (world frame)."""

    humanoid_xy: np.ndarray  # (2,)
    humanoid_yaw: float
    object_pos: np.ndarray  # (3,) object-frame origin in world
    object_yaw: float
    goal: np.ndarray  # (3,) carry: box centre goal; sit: pelvis seat target; climb: pelvis standing target
    mass_kg: float
    friction: float


class Scene:
    """One env's compiled humanoid + object model with index tables for fast state access."""

    def __init__(
        self,
        cfg: SimConfig,
        obj: SceneObject | None,
        fixed: bool,
        pin_root: bool = False,
        sensors: bool = True,
    ) -> None:
        self.cfg = cfg
        self.obj = obj
        self.fixed = fixed
        self.model = compile_scene_model(cfg, obj, fixed, pin_root, sensors)
        self.data = mujoco.MjData(self.model)
        self.spec: HumanoidSpec = humanoid_spec(cfg)
        m = self.model
        self.body_ids = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in HUMANOID_BODY_NAMES]
        )
        if (self.body_ids < 0).any():
            raise RuntimeError("scene model lacks humanoid bodies; MJCF generation is broken")
        self.root_body = int(self.body_ids[0])
        self.obj_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object") if obj is not None else -1
        self.joint_qpos_adr = np.array(
            [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in self.spec.joint_names]
        )
        self.joint_dof_adr = np.array(
            [m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in self.spec.joint_names]
        )
        if obj is not None and not fixed:
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "object_root")
            self.obj_qpos_adr, self.obj_dof_adr = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
        else:
            self.obj_qpos_adr = self.obj_dof_adr = -1
        gclass = np.full(m.ngeom, GC_BODY, np.int8)
        gclass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, LEFT_HAND_GEOM)] = GC_LHAND
        gclass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, RIGHT_HAND_GEOM)] = GC_RHAND
        for f in FOOT_GEOMS:
            gclass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f)] = GC_FOOT
        gclass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")] = GC_FLOOR
        if self.obj_body >= 0:
            gclass[m.geom_bodyid == self.obj_body] = GC_OBJECT
        self.geom_class = gclass
        fall_geoms = np.isin(
            m.geom_bodyid, self.body_ids[[HUMANOID_BODY_NAMES.index(b) for b in FALL_BODIES]]
        )
        if not np.array_equal(fall_geoms, gclass == GC_BODY):  # the floor contact sensors match whole bodies
            raise RuntimeError("FALL_BODIES do not hold exactly the non-hand, non-foot humanoid geoms")
        self.sensors = SensorLayout.from_model(m, self.spec.joint_names) if m.nsensordata else None
        self.obj_geoms = np.flatnonzero(gclass == GC_OBJECT)
        self.base_obj_mass = float(m.body_mass[self.obj_body]) if self.obj_body >= 0 else 0.0
        self.base_obj_inertia = m.body_inertia[self.obj_body].copy() if self.obj_body >= 0 else None
        self.action_scale = self.spec.action_scale(cfg.action_scale)

    # ------------------------------------------------------------------ state writes
    def set_object_params(self, mass_kg: float, friction: float) -> None:
        """Write the episode's object mass (inertia scaled with it) and friction into this scene's model."""
        if self.obj_body < 0:
            return
        m = self.model
        m.body_mass[self.obj_body] = mass_kg
        m.body_inertia[self.obj_body] = self.base_obj_inertia * (mass_kg / self.base_obj_mass)
        m.geom_friction[self.obj_geoms, 0] = friction

    def reset(
        self,
        layout: EpisodeLayout,
        humanoid_qpos: np.ndarray | None = None,
        humanoid_qvel: np.ndarray | None = None,
        object_state: tuple[np.ndarray, ...] | None = None,
    ) -> None:
        """Reset physics to ``layout``; optional humanoid state (root 7 + joints, root 6 + joints) for RSI.

        A given humanoid state is re-anchored: its root xy moves to ``layout.humanoid_xy`` and its
        heading to ``layout.humanoid_yaw`` (height, tilt and joint angles kept). ``object_state``
        ``(pos (3,), quat (4,) wxyz, linvel (3,) world, angvel (3,) body frame)`` of a free object,
        given in the same frame as ``humanoid_qpos``, overrides the layout's object pose and moves
        rigidly with the humanoid (object-aware RSI; requires ``humanoid_qpos``).
        """
        if object_state is not None and (humanoid_qpos is None or self.obj_qpos_adr < 0):
            raise ValueError("object_state needs a humanoid_qpos and a free (non-fixed) object in the scene")
        m, d = self.model, self.data
        m.opt.disableflags &= ~int(
            mujoco.mjtDisableBit.mjDSBL_SENSOR
        )  # a stepping loop may have left them off
        mujoco.mj_resetData(m, d)
        self.set_object_params(layout.mass_kg, layout.friction)
        if self.obj_body >= 0:
            q_obj = yaw_quat(np.array(layout.object_yaw))
            if self.fixed:
                m.body_pos[self.obj_body] = layout.object_pos
                m.body_quat[self.obj_body] = q_obj
            else:
                d.qpos[self.obj_qpos_adr : self.obj_qpos_adr + 3] = layout.object_pos
                d.qpos[self.obj_qpos_adr + 3 : self.obj_qpos_adr + 7] = q_obj
        q_yaw = yaw_quat(np.array(layout.humanoid_yaw))
        nj = self.spec.num_actions
        if humanoid_qpos is None:
            d.qpos[0:2] = layout.humanoid_xy
            d.qpos[2] = HUMANOID_STANDING_PELVIS_HEIGHT
            d.qpos[3:7] = q_yaw
            d.qpos[self.joint_qpos_adr] = self.spec.default_pose
        else:
            hq = np.asarray(humanoid_qpos, float)
            if hq.shape != (7 + nj,):
                raise ValueError(
                    f"humanoid_qpos must be (7+{nj},) = root pos, root quat wxyz, joint angles; got {hq.shape}"
                )
            dyaw = layout.humanoid_yaw - float(heading_angle(hq[3:7]))
            rot = yaw_quat(np.array(dyaw))
            d.qpos[0:2] = layout.humanoid_xy
            d.qpos[2] = hq[2]
            d.qpos[3:7] = quat_mul(rot, hq[3:7])
            d.qpos[self.joint_qpos_adr] = hq[7:]
            if humanoid_qvel is not None:
                hv = np.asarray(humanoid_qvel, float)
                if hv.shape != (6 + nj,):
                    raise ValueError(f"humanoid_qvel must be (6+{nj},); got {hv.shape}")
                d.qvel[0:3] = quat_rotate(rot, hv[0:3])
                d.qvel[3:6] = hv[3:6]  # free-joint angular velocity is in the body frame
                d.qvel[self.joint_dof_adr] = hv[6:]
            if object_state is not None:
                o_pos, o_quat, o_lin, o_ang = (np.asarray(x, float) for x in object_state)
                a = self.obj_qpos_adr
                d.qpos[a : a + 2] = (
                    layout.humanoid_xy + quat_rotate(rot, np.append(o_pos[:2] - hq[:2], 0.0))[:2]
                )
                d.qpos[a + 2] = o_pos[2]
                d.qpos[a + 3 : a + 7] = quat_mul(rot, o_quat)
                v = self.obj_dof_adr
                d.qvel[v : v + 3] = quat_rotate(rot, o_lin)
                d.qvel[v + 3 : v + 6] = o_ang  # body-frame angular velocity: unchanged by a world yaw
        d.ctrl[:] = (
            self.spec.default_pose
            if humanoid_qpos is None
            else np.clip(
                d.qpos[self.joint_qpos_adr], self.spec.joint_range[:, 0], self.spec.joint_range[:, 1]
            )
        )
        mujoco.mj_forward(m, d)
        if humanoid_qpos is not None:  # lift a reference pose that penetrates the floor
            lowest = self.min_humanoid_height()
            if lowest < 0.0:
                d.qpos[2] -= lowest - 0.005
                if object_state is not None:  # keep the hands' hold on the object
                    d.qpos[self.obj_qpos_adr + 2] -= lowest - 0.005
                mujoco.mj_forward(m, d)

    def min_humanoid_height(self) -> float:
        """Lowest z of the humanoid's feet boxes and other geoms' surfaces (approximate, metres)."""
        m, d = self.model, self.data
        z = np.inf
        for g in np.flatnonzero(np.isin(self.geom_class, (GC_BODY, GC_LHAND, GC_RHAND, GC_FOOT))):
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                corners = BOX_CORNER_SIGNS * m.geom_size[g]
                zz = (d.geom_xmat[g].reshape(3, 3) @ corners.T)[2] + d.geom_xpos[g, 2]
                z = min(z, float(zz.min()))
            elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                axis = d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
                z = min(z, float(d.geom_xpos[g, 2] - abs(axis[2]) - m.geom_size[g, 0]))
            else:
                z = min(z, float(d.geom_xpos[g, 2] - m.geom_size[g, 0]))
        return z

    # ------------------------------------------------------------------ reads
    def contact_flags(self) -> np.ndarray:
        """(3,) bool [left hand–object, right hand–object, fall body–floor] of the current contact list
        (from the contact sensors; a scene compiled without sensors scans ``d.contact``)."""
        if self.sensors is None:
            return contact_flags(self.data, self.geom_class)
        return self.sensors.flags(self.data.sensordata)

    def hand_object_contacts(self) -> np.ndarray:
        """(2,) bool [left, right]: a hand geom touches an object geom in the current contact list."""
        return self.contact_flags()[:2]


def fixed_object_scene(obj: SceneObject, sim: SimConfig, pos: np.ndarray | None = None) -> Scene:
    """A sensor-less scene (playback checks, rendering) with ``obj`` fixed at yaw 0 with its centre at ``pos (3,)``
    (default: resting on the floor at the origin, ``(0, 0, extents_z / 2)``), the humanoid at its default pose."""
    scene = Scene(sim, obj, fixed=True, sensors=False)
    centre = np.array([0.0, 0.0, obj.extents[2] / 2]) if pos is None else np.asarray(pos, float)
    scene.reset(
        EpisodeLayout(
            humanoid_xy=np.zeros(2),
            humanoid_yaw=0.0,
            object_pos=centre,
            object_yaw=0.0,
            goal=np.zeros(3),
            mass_kg=obj.mass_kg,
            friction=obj.friction,
        )
    )
    return scene


def contact_flags(data: mujoco.MjData, geom_class: np.ndarray) -> np.ndarray:
    """(3,) bool: [left hand–object, right hand–object, non-foot/non-hand humanoid geom–floor]."""
    n = data.ncon
    if n == 0:
        return np.zeros(3, bool)
    g = data.contact.geom[:n]
    ok = data.contact.dist[:n] <= 0.0
    a, b = geom_class[g[:, 0]], geom_class[g[:, 1]]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    left = np.any(ok & (lo == GC_LHAND) & (hi == GC_OBJECT))
    right = np.any(ok & (lo == GC_RHAND) & (hi == GC_OBJECT))
    fall = np.any(ok & (lo == GC_BODY) & (hi == GC_FLOOR))
    return np.array([left, right, fall])


def clear_of_footprint(xy: np.ndarray, half_xy: np.ndarray, yaw: float, clearance: float) -> np.ndarray:
    """(2,) ``xy`` (object at the origin) moved outward along its ray from the object centre until it lies
    outside the object's footprint (rectangle of half sizes ``half_xy``, rotated by ``yaw``) grown by
    ``clearance`` metres on every side, so the humanoid never starts inside or against the object."""
    r = float(np.hypot(*xy))
    u = xy / r if r > 1e-9 else np.array([1.0, 0.0])
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.abs([c * u[0] + s * u[1], -s * u[0] + c * u[1]])  # ray direction in the object frame
    exit_r = min((h + clearance) / a for h, a in zip(half_xy, local, strict=False) if a > 1e-9)
    return u * exit_r if r < exit_r else np.asarray(xy, float)


def sample_layout(task: TaskConfig, obj: SceneObject, rng: np.random.Generator) -> EpisodeLayout:
    """Paper randomisation (docs/paper.md#randomisation): humanoid ``start_distance`` from the object centre (at least
    ``start_clearance`` outside its footprint; curricula may narrow it to ``start_arc_deg`` around the object's front
    and turn it toward / away from the object), carry goal ``goal_distance`` around the box's start;
    mass × U(mass_scale), friction ~ U(friction_range)."""
    obj_yaw = float(rng.uniform(-np.pi, np.pi))
    obj_pos = np.array([0.0, 0.0, obj.extents[2] / 2])
    r = rng.uniform(*task.start_distance)
    if task.start_arc_deg < 180.0:  # a sector around the object's front (+X); else the paper's any direction
        arc = np.deg2rad(task.start_arc_deg)
        ang = obj_yaw + rng.uniform(-arc, arc)
    else:
        ang = rng.uniform(-np.pi, np.pi)
    hxy = np.array([r * np.cos(ang), r * np.sin(ang)])
    u = rng.random()
    if u < task.face_object_prob + task.back_to_object_prob:
        toward = float(np.arctan2(-hxy[1], -hxy[0]))
        hyaw = toward if u < task.face_object_prob else toward + np.pi
        if task.start_yaw_jitter_deg > 0:
            jitter = np.deg2rad(task.start_yaw_jitter_deg)
            hyaw += float(rng.uniform(-jitter, jitter))
        hyaw = float(np.arctan2(np.sin(hyaw), np.cos(hyaw)))
    else:
        hyaw = float(rng.uniform(-np.pi, np.pi))
    hxy = clear_of_footprint(hxy, obj.extents[:2] / 2, obj_yaw, task.start_clearance)
    from padhoi.sim.tasks import get_task  # the task owns its goal (scene.py knows no task)

    goal = get_task(task.task).sample_goal(task, obj, obj_pos, obj_yaw, rng)
    return EpisodeLayout(
        humanoid_xy=hxy,
        humanoid_yaw=hyaw,
        object_pos=obj_pos,
        object_yaw=obj_yaw,
        goal=goal,
        mass_kg=float(obj.mass_kg * rng.uniform(*task.mass_scale)),
        friction=float(rng.uniform(*task.friction_range)),
    )


def object_world_corners(obj_pos: np.ndarray, obj_quat: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(N, 8, 3) world corners from (N,3) positions, (N,4) quats and (N,8,3) object-frame corners."""
    return np.einsum("nij,nkj->nki", quat_to_matrix(obj_quat), corners) + obj_pos[:, None, :]


__all__ = [
    "SceneObject",
    "box_object",
    "scene_mjcf",
    "state_sensor_xml",
    "SensorLayout",
    "FALL_BODIES",
    "compile_scene_model",
    "Scene",
    "EpisodeLayout",
    "sample_layout",
    "contact_flags",
    "object_world_corners",
    "BOX_CORNER_SIGNS",
    "DIVERGENCE_WARNINGS",
    "diverged",
]
