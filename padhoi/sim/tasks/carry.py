"""carry: walk to the box, lift it above h/2 + 0.2 m, carry it to the goal, put it down (TokenHSI style)."""

from __future__ import annotations

import numpy as np

from padhoi.body.constants import HUMANOID_HAND_BODIES
from padhoi.sim.observations import BatchState
from padhoi.sim.tasks.base import Task, TaskContext, approach_speed_reward, goal_obs, object_obs

# weights of the terms (sum 1): walk pos/vel, hands near box, lift, box→goal pos/vel, put down
CARRY_WEIGHTS: dict[str, float] = {
    "walk_pos": 0.1, "walk_vel": 0.1, "hands": 0.2, "lift": 0.1, "carry_pos": 0.2, "carry_vel": 0.1, "put_down": 0.2,
}
LIFT_CLEARANCE = 0.2  # m above the resting height
HANDS_RADIUS = 0.7  # m: hand term active when the pelvis is this close to the box (or the box is lifted)
GOAL_RADIUS = 0.2  # m (xy): success radius
PUT_DOWN_RADIUS = 0.3  # m (xy): put-down term active within this distance of the goal
REST_TOLERANCE = 0.05  # m: box counts as put down when its centre is within this of the goal height


class CarryTask(Task):
    name = "carry"
    fixed_object = False
    text = "A person approaches a box, picks it up, and places it in the designated location."
    task_obs_dim = 3 + 6 + 3 + 3 + 3 + 24 + 3

    def task_obs(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        return np.concatenate([*object_obs(state, ctx, with_velocity=True), goal_obs(state, ctx)], 1).astype(np.float32)

    def reward(self, state: BatchState, ctx: TaskContext) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        root = state.body_pos[:, 0]
        box = state.obj_pos
        rest_z = ctx.extents[:, 2] / 2
        d_rb2 = ((box[:, :2] - root[:, :2]) ** 2).sum(-1)
        near_box = d_rb2 < 0.5 ** 2
        walk_pos = np.where(near_box, 1.0, np.exp(-0.5 * d_rb2))
        walk_vel = approach_speed_reward(root[:, :2], state.body_linvel[:, 0, :2], box[:, :2])
        hands = state.body_pos[:, list(HUMANOID_HAND_BODIES)]
        hand_err = ((hands - box[:, None]) ** 2).sum(-1).mean(-1)
        lifted = box[:, 2] > rest_z + 0.05
        d_bg2 = ((ctx.goal[:, :2] - box[:, :2]) ** 2).sum(-1)
        at_goal = d_bg2 < PUT_DOWN_RADIUS ** 2
        hands_r = np.where((d_rb2 < HANDS_RADIUS ** 2) | lifted, np.exp(-5.0 * hand_err), 0.0)
        hands_r = np.where(at_goal & ~lifted, 1.0, hands_r)
        lift_target = rest_z + LIFT_CLEARANCE
        lift_r = np.where(box[:, 2] >= lift_target, 1.0, np.exp(-10.0 * (lift_target - box[:, 2]) ** 2))
        lift_r = np.where(at_goal, 1.0, lift_r)
        carry_pos = np.exp(-10.0 * d_bg2)
        carry_vel = approach_speed_reward(box[:, :2], state.obj_linvel[:, :2], ctx.goal[:, :2])
        put_down = np.where(at_goal, np.exp(-10.0 * (box[:, 2] - ctx.goal[:, 2]) ** 2), 0.0)
        terms = {"walk_pos": walk_pos, "walk_vel": walk_vel, "hands": hands_r, "lift": lift_r,
                 "carry_pos": carry_pos, "carry_vel": carry_vel, "put_down": put_down}
        total = sum(CARRY_WEIGHTS[k] * v for k, v in terms.items())
        return total, terms

    def success(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        d_bg2 = ((ctx.goal[:, :2] - state.obj_pos[:, :2]) ** 2).sum(-1)
        return (d_bg2 < GOAL_RADIUS ** 2) & (np.abs(state.obj_pos[:, 2] - ctx.goal[:, 2]) < REST_TOLERANCE)
