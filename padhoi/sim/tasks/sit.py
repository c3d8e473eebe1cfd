"""sit: approach a chair and sit on it. r = 0.7 exp(-10 d²) + 0.3 approach speed (TokenHSI)."""

from __future__ import annotations

import numpy as np

from padhoi.sim.observations import BatchState
from padhoi.sim.tasks.base import StaticObjectTask, TaskContext, approach_speed_reward

SIT_SUCCESS_RADIUS = 0.25  # m, pelvis to seat target (3D)


class SitTask(StaticObjectTask):
    name = "sit"
    text = "A person approaches and sits on a chair."
    reward_weights = {"pos": 0.7, "vel": 0.3}

    def reward_terms(self, state: BatchState, ctx: TaskContext) -> dict[str, np.ndarray]:
        root = state.body_pos[:, 0]
        d2 = ((ctx.goal - root) ** 2).sum(-1)
        pos = np.exp(-10.0 * d2)
        vel = approach_speed_reward(root[:, :2], state.body_linvel[:, 0, :2], ctx.goal[:, :2])
        return {"pos": pos, "vel": vel}

    def success(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        return ((ctx.goal - state.body_pos[:, 0]) ** 2).sum(-1) < SIT_SUCCESS_RADIUS ** 2
