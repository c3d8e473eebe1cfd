"""Position IK of the simulated humanoid (``humanoid_mjcf``: free root + A hinges) onto SMPL-24 joint positions.

:class:`HumanoidIK`: per frame, damped least squares on this MJCF's Jacobians (``mj_jac``) of the 15 body origins
(targets: SMPL joints ``HUMANOID_TO_SMPL``), plus a toe point on each foot (SMPL ``l_foot``/``r_foot``, sets the foot
pitch/yaw) and a head point (SMPL ``head``, sets the head pitch/roll); warm-started from the previous frame, joints
clipped to their ranges every iteration; a weak prior holds the knee side hinges, the foot roll and the head twist
at 0 (:data:`IK_TARGETS`, :data:`_PRIOR_JOINTS`). Used by ``padhoi.sim.climb_segment_fit``.

Units: metres, radians; quaternions wxyz.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from padhoi.body.constants import HUMANOID_BODY_NAMES, HUMANOID_TO_SMPL, SMPL_JOINT_INDEX
from padhoi.geometry.rotations import yaw_quat
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.mjcf import humanoid_mjcf, humanoid_spec
from padhoi.sim.scene import BOX_CORNER_SIGNS

# IK target points: (humanoid body, point in the body frame (m), SMPL-24 joint, weight)
TOE_POINT = (
    0.145,
    0.0,
    -0.058,
)  # foot frame: SMPL toe joint of a flat foot (mocap ankle->toe ≈ 0.159 m, 0.06 down)
HEAD_POINT = (0.0, 0.0, 0.15)  # head frame: SMPL head joint (mocap neck->head ≈ 0.15 m, upward)
_BODY_WEIGHTS = {
    "pelvis": 3.0,
    "torso": 0.3,
    "head": 0.3,
    "right_thigh": 1.0,
    "left_thigh": 1.0,
    "right_shin": 1.5,
    "left_shin": 1.5,
    "right_foot": 3.0,
    "left_foot": 3.0,
}
_UPPER_LIMB_WEIGHT = 0.5  # shoulders, elbows, wrists (their bone lengths differ most from the mocap)
IK_TARGETS: tuple[tuple[str, tuple[float, float, float], int, float], ...] = tuple(
    [
        (b, (0.0, 0.0, 0.0), HUMANOID_TO_SMPL[i], _BODY_WEIGHTS.get(b, _UPPER_LIMB_WEIGHT))
        for i, b in enumerate(HUMANOID_BODY_NAMES)
    ]
    + [
        ("right_foot", TOE_POINT, SMPL_JOINT_INDEX["r_foot"], 1.5),
        ("left_foot", TOE_POINT, SMPL_JOINT_INDEX["l_foot"], 1.5),
        ("head", HEAD_POINT, SMPL_JOINT_INDEX["head"], 0.3),
    ]
)
_PRIOR_JOINTS = (
    "right_shin_x",
    "right_shin_z",
    "left_shin_x",
    "left_shin_z",
    "right_foot_x",
    "left_foot_x",
    "head_z",
)


@dataclass
class IKResult:
    """IK of T frames: ``qpos (T, 7+A)`` (joints within range), ``body_error (T, 15)`` m distance of each body origin to
    its target, ``limit_excess (T,)`` rad the last update of each frame pushed a joint past its range (clipped away),
    ``at_limit (T,)`` bool some joint sits at a range end."""

    qpos: np.ndarray
    body_error: np.ndarray
    limit_excess: np.ndarray
    at_limit: np.ndarray


class HumanoidIK:
    """Position IK of the humanoid MJCF (``humanoid_mjcf(sim)``, free root + A hinges) onto :data:`IK_TARGETS`.

    Each iteration: ``mj_kinematics`` + ``mj_comPos``, ``mj_jac`` of every target point, weighted damped least squares
    ``(JᵀWJ + λ²I + P) dq = JᵀW e − P q`` (``P``: prior weight on :data:`_PRIOR_JOINTS`), ``mj_integratePos``, joints
    clipped to their ranges."""

    def __init__(self, sim: SimConfig | None = None, damping: float = 0.03, prior: float = 0.3) -> None:
        self.sim = sim or SimConfig()
        self.spec = humanoid_spec(self.sim)
        self.model = mujoco.MjModel.from_xml_string(humanoid_mjcf(self.sim))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.body = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b, *_ in IK_TARGETS])
        self.local = np.array([p for _, p, *_ in IK_TARGETS], float)
        self.smpl = np.array([j for *_, j, _ in IK_TARGETS])
        self.sqrt_w = np.sqrt(np.repeat([w for *_, w in IK_TARGETS], 3))
        self.lo, self.hi = self.spec.joint_range[:, 0], self.spec.joint_range[:, 1]
        reg = np.full(m.nv, damping**2)
        prior_w = np.zeros(m.nv)
        for j in _PRIOR_JOINTS:
            if j in self.spec.joint_names:
                prior_w[6 + self.spec.joint_names.index(j)] = prior**2
        self.reg, self.prior_w = reg, prior_w
        self._jac = np.zeros((3 * len(IK_TARGETS), m.nv))
        self._dq = np.zeros(m.nv)
        self._diag = np.diag_indices(m.nv)

    def targets(self, joints: np.ndarray) -> np.ndarray:
        """``(T, 24, 3)`` SMPL-24 joints -> ``(T, K, 3)`` IK target positions (:data:`IK_TARGETS` order)."""
        return np.asarray(joints, float)[:, self.smpl]

    def points(self) -> np.ndarray:
        """``(K, 3)`` world target points of the current ``data`` (after kinematics)."""
        d = self.data
        return d.xpos[self.body] + np.einsum("kij,kj->ki", d.xmat[self.body].reshape(-1, 3, 3), self.local)

    def initial_qpos(self, joints: np.ndarray) -> np.ndarray:
        """``(7+A,)`` start for frame 0 of ``joints (24, 3)``: root at the pelvis, yaw from the hips (left = +Y), rest pose."""
        j = np.asarray(joints, float)
        left = j[SMPL_JOINT_INDEX["l_hip"]] - j[SMPL_JOINT_INDEX["r_hip"]]
        q = np.zeros(self.model.nq)
        q[:3] = j[0]
        q[3:7] = yaw_quat(np.array(np.arctan2(-left[0], left[1])))
        return q

    def _iterate(self, q: np.ndarray, target: np.ndarray) -> float:
        """One DLS update of ``q (nq,)`` in place toward ``target (K, 3)``; returns the joint-range excess (rad) of the
        unclipped update."""
        m, d = self.model, self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        pts = self.points()
        jac = self._jac
        for k in range(len(self.body)):
            mujoco.mj_jac(m, d, jac[3 * k : 3 * k + 3], None, pts[k], int(self.body[k]))
        e = (target - pts).reshape(-1) * self.sqrt_w
        jw = jac * self.sqrt_w[:, None]
        h = jw.T @ jw
        h[self._diag] += self.reg + self.prior_w
        g = jw.T @ e
        g[6:] -= self.prior_w[6:] * q[7:]
        self._dq[:] = np.linalg.solve(h, g)
        mujoco.mj_integratePos(m, q, self._dq, 1.0)
        jq = q[7:]
        excess = float(max((jq - self.hi).max(), (self.lo - jq).max(), 0.0))
        np.clip(jq, self.lo, self.hi, out=jq)
        return excess

    def solve(
        self,
        targets: np.ndarray,
        iters: int = 6,
        first_iters: int = 80,
        q0: np.ndarray | None = None,
        joints0: np.ndarray | None = None,
    ) -> IKResult:
        """IK of ``targets (T, K, 3)`` frame by frame (``first_iters`` on frame 0 from ``q0`` or
        :meth:`initial_qpos` of ``joints0 (24, 3)``, then ``iters`` per frame warm-started from the previous one)."""
        t_n = len(targets)
        if q0 is None:
            if joints0 is None:
                raise ValueError("HumanoidIK.solve needs q0 or joints0 to start frame 0")
            q0 = self.initial_qpos(joints0)
        q = np.asarray(q0, float).copy()
        q[7:] = np.clip(q[7:], self.lo, self.hi)
        out = np.zeros((t_n, self.model.nq))
        excess = np.zeros(t_n)
        for t in range(t_n):
            for _ in range(first_iters if t == 0 else iters):
                excess[t] = self._iterate(q, targets[t])
            out[t] = q
        pos, _ = self.forward(out)
        err = np.linalg.norm(pos - targets[:, :15], axis=-1)
        at_limit = ((out[:, 7:] <= self.lo + 1e-9) | (out[:, 7:] >= self.hi - 1e-9)).any(1)
        return IKResult(out, err, excess, at_limit)

    def forward(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Kinematics of ``qpos (T, nq)``: body origins ``(T, 15, 3)`` and foot-box corners ``(T, 2, 8, 3)`` [right, left]."""
        m, d = self.model, self.data
        feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in ("right_foot", "left_foot")]
        half = [BOX_CORNER_SIGNS * m.geom_size[g] for g in feet]
        pos = np.zeros((len(qpos), 15, 3))
        corners = np.zeros((len(qpos), 2, 8, 3))
        for t, q in enumerate(qpos):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            pos[t] = d.xpos[1:16]
            for f, g in enumerate(feet):
                corners[t, f] = half[f] @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
        return pos, corners


__all__ = [
    "HEAD_POINT",
    "IK_TARGETS",
    "IKResult",
    "HumanoidIK",
    "TOE_POINT",
]
