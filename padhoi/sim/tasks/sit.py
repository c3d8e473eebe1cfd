"""sit: approach a chair and sit on it. r = 0.7 exp(-10 d²) + 0.3 approach speed (TokenHSI).

A third term, ``seated`` (default weight 0, so the paper's reward is unchanged; a curriculum stage turns it on
with ``reward_weights``), pays the posture of a person sitting: ``exp(-10 d²) · upright · feet``, with
``upright`` = 1 for a torso within 30° of vertical falling linearly to 0 at 60°, and ``feet`` = the mean over the
two feet of ``1 − (foot height − ankle height) / 0.1 m`` (clipped to [0, 1]). Measured on the first experts: the
paper's terms alone were maximised by falling backwards onto the seat, pelvis on its front edge, legs straight and
the torso lying on the backrest.

Strict success (the headline figure, :meth:`SitTask.strict_condition`): the pelvis over the seat surface (inside
the seat's footprint grown by ``SEAT_MARGIN_M``, at most ``SEAT_PELVIS_MAX_M`` above it), the torso tilted < 30°,
both feet on the floor (foot origin within ``FOOT_DOWN_TOLERANCE`` of its standing height), held ≥ 1 s, no fall.
"""

from __future__ import annotations

import numpy as np

from padhoi.body.constants import HUMANOID_ANKLE_HEIGHT as ANKLE_HEIGHT
from padhoi.sim.observations import BatchState
from padhoi.sim.tasks.base import (
    FOOT_DOWN_TOLERANCE,
    MAX_TORSO_TILT_COS,
    StaticObjectTask,
    TaskContext,
    approach_speed_reward,
    feet_height,
    in_object_frame,
    torso_tilt_cos,
)

SIT_SUCCESS_RADIUS = 0.25  # m, pelvis to seat target (3D)
SEAT_MARGIN_M = (
    0.05  # m: the pelvis may be this far outside the seat's footprint (its sphere still rests on the seat)
)
SEAT_PELVIS_MAX_M = 0.25  # m: pelvis origin at most this far above the seat surface (and not below it)
UPRIGHT_ZERO_COS = float(np.cos(np.deg2rad(60.0)))  # the seated term's upright factor is 0 from 60° of tilt
FACING_RADIUS_M = 0.8  # m (xy, pelvis to seat target): the facing term is active this close


class SitTask(StaticObjectTask):
    name = "sit"
    text = "A person approaches and sits on a chair."
    reward_weights = {"pos": 0.7, "vel": 0.3, "seated": 0.0, "facing": 0.0}

    def reward_terms(self, state: BatchState, ctx: TaskContext) -> dict[str, np.ndarray]:
        root = state.body_pos[:, 0]
        d2 = ((ctx.goal - root) ** 2).sum(-1)
        pos = np.exp(-10.0 * d2)
        vel = approach_speed_reward(root[:, :2], state.body_linvel[:, 0, :2], ctx.goal[:, :2])
        upright = np.clip(
            (torso_tilt_cos(state) - UPRIGHT_ZERO_COS) / (MAX_TORSO_TILT_COS - UPRIGHT_ZERO_COS), 0.0, 1.0
        )
        feet = np.clip(1.0 - (feet_height(state) - ANKLE_HEIGHT) / 0.1, 0.0, 1.0).mean(-1)
        # facing: within FACING_RADIUS_M of the seat the pelvis heading agrees with the chair's (its +X: a seated person
        # looks along it), i.e. the person has turned its back to the chair, as the authored sit_down clip starts
        chair_fwd = state.obj_rotmat[:, :2, 0]
        heading = state.body_rotmat[:, 0, :2, 0]
        norms = np.linalg.norm(chair_fwd, axis=-1) * np.linalg.norm(heading, axis=-1)
        cos = (chair_fwd * heading).sum(-1) / np.maximum(norms, 1e-9)
        near = ((ctx.goal[:, :2] - root[:, :2]) ** 2).sum(-1) < FACING_RADIUS_M**2
        facing = np.where(near, np.clip(cos, 0.0, 1.0), 0.0)
        return {"pos": pos, "vel": vel, "seated": pos * upright * feet, "facing": facing}

    def success(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        return ((ctx.goal - state.body_pos[:, 0]) ** 2).sum(-1) < SIT_SUCCESS_RADIUS**2

    def strict_condition(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        """Seated like a person (module docstring); needs ``ctx.seat_box`` (all False without it)."""
        if ctx.seat_box is None:
            return np.zeros(state.n, bool)
        p = in_object_frame(state, state.body_pos[:, 0])
        lo, hi = ctx.seat_box[:, 0], ctx.seat_box[:, 1]
        over = ((p[:, :2] >= lo[:, :2] - SEAT_MARGIN_M) & (p[:, :2] <= hi[:, :2] + SEAT_MARGIN_M)).all(-1)
        height = (p[:, 2] >= hi[:, 2]) & (p[:, 2] <= hi[:, 2] + SEAT_PELVIS_MAX_M)
        upright = torso_tilt_cos(state) > MAX_TORSO_TILT_COS
        feet = (feet_height(state) < ANKLE_HEIGHT + FOOT_DOWN_TOLERANCE).all(-1)
        return over & height & upright & feet
