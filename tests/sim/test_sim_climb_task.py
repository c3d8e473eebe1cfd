"""Climb reward: stepping up and standing on the platform pays; sitting on its edge with raised feet does not."""

import numpy as np

from padhoi.body.constants import HUMANOID_FOOT_BODIES, HUMANOID_STANDING_PELVIS_HEIGHT
from padhoi.sim.observations import BatchState
from padhoi.sim.tasks import get_task
from padhoi.sim.tasks.base import TaskContext
from padhoi.sim.tasks.climb import ANKLE_HEIGHT

TOP = 0.3  # m, platform top; 1 x 1 m platform centred at the origin
GOAL = np.array([0.0, 0.0, TOP + HUMANOID_STANDING_PELVIS_HEIGHT])
SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


def _climb(pelvis, feet_z, pelvis_vel=(0.0, 0.0, 0.0)):
    """One env: every body at ``pelvis`` except the feet (at ``feet_z`` under the pelvis)."""
    bp = np.tile(np.asarray(pelvis, float), (1, 15, 1))
    for b, z in zip(HUMANOID_FOOT_BODIES, feet_z, strict=False):
        bp[0, b, 2] = z
    vel = np.zeros((1, 15, 3))
    vel[0, 0] = pelvis_vel
    q = np.tile([1.0, 0, 0, 0], (1, 15, 1))
    state = BatchState(
        bp,
        q,
        vel,
        np.zeros((1, 15, 3)),
        np.zeros((1, 32)),
        np.zeros((1, 32)),
        np.array([[0.0, 0, TOP / 2]]),
        np.array([[1.0, 0, 0, 0]]),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.zeros((1, 2), bool),
        np.zeros(1, bool),
        np.zeros(1),
    )
    ctx = TaskContext(
        GOAL[None], np.array([[1.0, 1.0, TOP]]), (SIGNS * [0.5, 0.5, TOP / 2])[None], np.array([TOP])
    )
    task = get_task("climb")
    r, terms = task.reward(state, ctx)
    return float(r[0]), {k: float(v[0]) for k, v in terms.items()}, bool(task.success(state, ctx)[0])


def test_climb_reward_orders_the_phases_and_closes_the_edge_sitting_hack():
    floor_feet, top_feet = (ANKLE_HEIGHT, ANKLE_HEIGHT), (TOP + ANKLE_HEIGHT, TOP + ANKLE_HEIGHT)
    stand_by = _climb([-0.8, 0, HUMANOID_STANDING_PELVIS_HEIGHT], floor_feet)
    walk_in = _climb([-0.8, 0, HUMANOID_STANDING_PELVIS_HEIGHT], floor_feet, pelvis_vel=(1.5, 0, 0))
    one_up = _climb([-0.55, 0, HUMANOID_STANDING_PELVIS_HEIGHT + 0.05], (ANKLE_HEIGHT, TOP + ANKLE_HEIGHT))
    on_top = _climb(GOAL, top_feet)
    # the hack a policy found: seated on the edge (pelvis just above the top), feet lifted to the top height
    seated = _climb([-0.45, 0, TOP + 0.1], top_feet)
    assert on_top[2] and not any(x[2] for x in (stand_by, walk_in, one_up, seated))
    assert on_top[0] > 0.95
    assert stand_by[0] < walk_in[0] and stand_by[0] < one_up[0] < on_top[0]
    assert seated[1]["foot"] == 0.0 and seated[1]["vel"] == 0.0  # no foot term without legs under the pelvis
    assert seated[0] < one_up[0] and seated[0] < walk_in[0]
    assert one_up[1]["foot"] > 0.3 and on_top[1]["vel"] == 1.0
