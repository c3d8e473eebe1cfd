"""Strict success (the headline figure): each task's posture condition, and the env's hold-for-1-s counting."""

import numpy as np
import pytest

from padhoi.body.constants import HUMANOID_ANKLE_HEIGHT, HUMANOID_FOOT_BODIES, HUMANOID_STANDING_PELVIS_HEIGHT
from padhoi.sim.configuration_sim import SimConfig, default_task_config
from padhoi.sim.observations import BatchState
from padhoi.sim.tasks import fallback_objects, get_task
from padhoi.sim.tasks.base import TaskContext
from padhoi.sim.vec_env import make_vec_env

SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
TILT_60 = np.array([np.cos(np.pi / 6), 0.0, np.sin(np.pi / 6), 0.0])  # 60° about +Y (wxyz)


def _state(pelvis, feet, obj_pos, torso_quat=(1.0, 0, 0, 0), contacts=(False, False), obj_vel=(0.0, 0, 0)):
    bp = np.tile(np.asarray(pelvis, float), (1, 15, 1))
    for b, f in zip(HUMANOID_FOOT_BODIES, feet, strict=False):
        bp[0, b] = f
    q = np.tile([1.0, 0, 0, 0], (1, 15, 1))
    q[0, 1] = torso_quat
    return BatchState(
        bp,
        q,
        np.zeros((1, 15, 3)),
        np.zeros((1, 15, 3)),
        np.zeros((1, 32)),
        np.zeros((1, 32)),
        np.asarray([obj_pos], float),
        np.array([[1.0, 0, 0, 0]]),
        np.asarray([obj_vel], float),
        np.zeros((1, 3)),
        np.asarray([contacts], bool),
        np.zeros(1, bool),
        np.zeros(1),
    )


def test_strict_climb_needs_both_feet_on_top_and_standing():
    top = 0.3
    ctx = TaskContext(
        np.array([[0, 0, top + 0.89]]),
        np.array([[1.0, 1.0, top]]),
        (SIGNS * [0.5, 0.5, top / 2])[None],
        np.array([top]),
    )
    task = get_task("climb")
    up = top + HUMANOID_ANKLE_HEIGHT

    def strict(pelvis, feet):
        return bool(task.strict_condition(_state(pelvis, feet, [0, 0, top / 2]), ctx)[0])

    assert strict([0, 0, top + HUMANOID_STANDING_PELVIS_HEIGHT], [[0.05, -0.1, up], [0.05, 0.1, up]])
    assert not strict([0, 0, top + 0.5], [[0.05, -0.1, up], [0.05, 0.1, up]])  # crouched / kneeling on top
    assert not strict(
        [-0.45, 0, top + 0.9], [[-0.45, -0.1, HUMANOID_ANKLE_HEIGHT], [-0.3, 0.1, up]]
    )  # one foot up
    assert not strict(
        [0.7, 0, top + 0.9], [[0.7, -0.1, up], [0.7, 0.1, up]]
    )  # beside the platform, feet in the air


def test_strict_sit_needs_the_seat_an_upright_torso_and_feet_on_the_floor():
    chair = fallback_objects("sit")[0]
    centre = np.array([0.0, 0.0, chair.extents[2] / 2])
    seat = chair.seat_aabb()
    seat_top = centre[2] + seat[1, 2]
    ctx = TaskContext(
        np.array([centre + chair.seat_point() + [0, 0, 0.08]]),
        chair.extents[None],
        chair.corners()[None],
        np.array([chair.top_height()]),
        seat_box=seat[None],
    )
    task = get_task("sit")
    floor_feet = [[0.37, -0.08, HUMANOID_ANKLE_HEIGHT], [0.37, 0.08, HUMANOID_ANKLE_HEIGHT]]

    def strict(pelvis, feet=floor_feet, **kw):
        return bool(task.strict_condition(_state(pelvis, feet, centre, **kw), ctx)[0])

    seated = [-0.05, 0.0, seat_top + 0.06]
    assert strict(seated)
    assert not strict(seated, torso_quat=TILT_60)  # lying back on the backrest
    assert not strict(
        seated, feet=[[0.6, -0.08, 0.4], [0.6, 0.08, 0.4]]
    )  # legs straight out, feet in the air
    assert not strict([0.6, 0.0, seat_top + 0.06])  # in front of the seat
    assert not strict([-0.05, 0.0, seat_top + 0.5])  # standing over it
    assert not task.strict_condition(
        _state(seated, floor_feet, centre), TaskContext(ctx.goal, ctx.extents, ctx.corners, ctx.top_height)
    )[0]  # no seat known
    r_ok = task.reward_terms(_state(seated, floor_feet, centre), ctx)["seated"][0]
    r_back = task.reward_terms(_state(seated, floor_feet, centre, torso_quat=TILT_60), ctx)["seated"][0]
    assert r_ok > 0.5 and r_back < 1e-9


def test_strict_carry_needs_a_hand_lift_a_released_box_at_rest_and_an_upright_person():
    ext = np.array([0.35, 0.35, 0.35])
    goal = np.array([[2.0, 0.0, 0.175]])
    task = get_task("carry")

    def strict(
        lifted=True, contacts=(False, False), pelvis=(1.5, 0, 0.89), obj=(2.05, 0, 0.175), vel=(0.0, 0, 0)
    ):
        ctx = TaskContext(
            goal,
            ext[None],
            (SIGNS * ext / 2)[None],
            np.array([0.35]),
            was_lifted=np.array([lifted]),
            hand_lifted=np.array([lifted]),
        )
        st = _state(
            pelvis,
            [[1.5, -0.1, HUMANOID_ANKLE_HEIGHT], [1.5, 0.1, HUMANOID_ANKLE_HEIGHT]],
            obj,
            contacts=contacts,
            obj_vel=vel,
        )
        return bool(task.strict_condition(st, ctx)[0])

    assert strict()
    assert not strict(lifted=False)  # pushed there along the floor
    assert not strict(contacts=(True, False))  # still holding it
    assert not strict(pelvis=(1.5, 0, 0.5))  # crouched over it
    assert not strict(obj=(2.5, 0, 0.175))  # 0.5 m off the goal
    assert not strict(vel=(0.5, 0, 0))  # still moving


def _env_with_condition(task, frames, pattern, monkeypatch):
    """A standing humanoid (zero actions) whose strict condition is ``pattern(frame)``; returns the episode info."""
    env = make_vec_env(
        task, 1, sim=SimConfig(num_threads=1), task_config=default_task_config(task, episode_frames=frames)
    )
    monkeypatch.setattr(
        env.sim.task, "strict_condition", lambda state, ctx: np.array([pattern(int(env.sim.frame[0]))])
    )
    env.reset()
    for _ in range(frames):
        _, _, done, infos = env.step(np.zeros((1, env.sim.num_actions), np.float32))
    env.close()
    assert done[0] and not infos[0]["fell"]
    return infos[0]["episode"]


def test_env_counts_a_strict_success_only_when_held_for_a_second(monkeypatch):
    assert _env_with_condition("sit", 40, lambda t: t >= 5, monkeypatch)[
        "strict_success"
    ]  # 36 frames in a row
    assert not _env_with_condition("sit", 40, lambda t: t % 20 != 0, monkeypatch)[
        "strict_success"
    ]  # runs of 19
    ep = _env_with_condition(
        "sit", 40, lambda t: 5 <= t < 36, monkeypatch
    )  # 31 frames, then gone: still a success
    assert ep["strict_success"] and ep["strict_frames"] == 31


def test_env_strict_carry_must_hold_to_the_end(monkeypatch):
    assert _env_with_condition("carry", 40, lambda t: t >= 20, monkeypatch)[
        "strict_success"
    ]  # released for the last 21
    assert not _env_with_condition("carry", 40, lambda t: 5 <= t < 35, monkeypatch)[
        "strict_success"
    ]  # picked up again


def _chair_at_origin():
    """A fallback chair resting at the origin (yaw 0), its centre (3,) and a one-env sit context with its seat."""
    chair = fallback_objects("sit")[0]
    centre = np.array([0.0, 0.0, chair.extents[2] / 2])
    ctx = TaskContext(
        np.array([centre + chair.seat_point() + [0, 0, 0.08]]),
        chair.extents[None],
        chair.corners()[None],
        np.array([chair.top_height()]),
        seat_box=chair.seat_aabb()[None],
    )
    return chair, centre, ctx


def test_sit_facing_term_pays_turning_the_back_to_the_chair_near_it():
    chair, centre, ctx = _chair_at_origin()
    task = get_task("sit")
    feet = [[0.4, -0.08, HUMANOID_ANKLE_HEIGHT], [0.4, 0.08, HUMANOID_ANKLE_HEIGHT]]
    turn = np.array([0.0, 0.0, 0.0, 1.0])  # 180° about z: the pelvis faces -X (towards the chair)

    def facing(pelvis, pelvis_quat=(1.0, 0, 0, 0)):
        st = _state(pelvis, feet, centre)
        st.body_quat[0, 0] = pelvis_quat
        return float(task.reward_terms(st, ctx)["facing"][0])

    assert (
        facing([0.4, 0, 0.89]) == 1.0
    )  # in front of the seat, back to the chair (looking along the chair's +X)
    assert facing([0.4, 0, 0.89], turn) == 0.0  # facing the chair
    assert facing([2.0, 0, 0.89]) == 0.0  # too far away to count


def test_sit_front_term_leads_around_the_chair_to_its_front():
    chair, centre, ctx = _chair_at_origin()
    task = get_task("sit")
    front_x = chair.seat_aabb()[1, 0] + 0.35  # the approach point (object frame; the chair sits at yaw 0)
    feet = [[0.0, -0.08, HUMANOID_ANKLE_HEIGHT], [0.0, 0.08, HUMANOID_ANKLE_HEIGHT]]

    def front(pelvis, vel_xy):
        st = _state(pelvis, feet, centre)
        st.body_linvel[0, 0, :2] = vel_xy
        return float(task.reward_terms(st, ctx)["front"][0])

    behind = [-1.5, 0.05, 0.89]  # right behind the backrest
    half_w = (chair.seat_aabb()[1, 1] - chair.seat_aabb()[0, 1]) / 2
    around = np.array([front_x, half_w + 0.5]) - np.array(behind[:2])  # to the front corner on its own side
    around = 1.5 * around / np.linalg.norm(around)
    assert front(behind, around) > 0.99  # 1.5 m/s along the route around the chair
    assert front(behind, [1.5, 0.0]) < 0.7  # straight at the seat, through the backrest: much less
    assert front(behind, -around) == 0.0  # walking away
    beside = [0.8, 1.2, 0.89]  # past the seat's front edge, off to the side: straight for the front point
    to_front = np.array([front_x, 0.0]) - np.array(beside[:2])
    assert front(beside, 1.5 * to_front / np.linalg.norm(to_front)) > 0.99
    assert (
        front([front_x + 0.5, 0.0, 0.89], [0.0, 0.0]) == 1.0
    )  # already in front of the seat, standing still
    assert front([0.0, 2.0, 0.89], [0.0, 0.0]) == 0.0  # beside the chair, not moving
    assert task.reward_weights["front"] == 0.0  # the paper's reward is unchanged unless a recipe turns it on


def test_sit_near_term_pulls_from_afar_along_the_route():
    chair, centre, ctx = _chair_at_origin()
    task = get_task("sit")
    front_x = chair.seat_aabb()[1, 0] + 0.35  # the route's point in front of the seat (object frame, yaw 0)
    (_, lo_y, _), (_, hi_y, _) = chair.seat_aabb()
    cy, half_w = (lo_y + hi_y) / 2, (hi_y - lo_y) / 2
    feet = [[0.0, -0.08, HUMANOID_ANKLE_HEIGHT], [0.0, 0.08, HUMANOID_ANKLE_HEIGHT]]

    def near(pelvis):
        return float(task.reward_terms(_state(pelvis, feet, centre), ctx)["near"][0])

    far, mid = near([front_x + 3.0, cy, 0.89]), near([front_x + 1.0, cy, 0.89])
    assert far == pytest.approx(np.exp(-0.5 * 9.0), rel=1e-6) and mid == pytest.approx(np.exp(-0.5), rel=1e-6)
    assert near([front_x - 0.2, cy, 0.89]) == 1.0  # in front of the seat, close: the posture terms take over
    behind = near(
        [-1.5, cy + 0.05, 0.89]
    )  # behind the backrest the pull is to the front corner on its own side
    corner = np.array([front_x, cy + half_w + 0.5])
    assert behind == pytest.approx(np.exp(-0.5 * float(((corner - [-1.5, cy + 0.05]) ** 2).sum())), rel=1e-6)
    assert task.reward_weights["near"] == 0.0  # the paper's reward is unchanged unless a recipe turns it on
