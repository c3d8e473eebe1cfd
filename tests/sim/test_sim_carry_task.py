"""Carry reward on hand-built states with known answers (box at rest / held / tipped, hands on faces)."""

import itertools

import numpy as np
import pytest

from padhoi.geometry.rotations import yaw_quat
from padhoi.sim.observations import BatchState
from padhoi.sim.tasks import get_task
from padhoi.sim.tasks.base import TaskContext
from padhoi.sim.tasks.carry import (
    CARRY_WEIGHTS,
    HAND_FACE_OFFSET,
    LEFT_HAND,
    LIFT_CLEARANCE,
    RIGHT_HAND,
    box_bottom_clearance,
    side_face_targets,
)

SIZE = np.array([0.3, 0.4, 0.34])  # box edges x, y, z (m)
REST_Z = SIZE[2] / 2
SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


def _ctx(n, goal=(2.0, 0.0, REST_Z), was_lifted=True):
    """Context of ``n`` envs; ``was_lifted``: the box was lifted earlier in the episode (carried, not pushed)."""
    return TaskContext(
        np.tile(goal, (n, 1)),
        np.tile(SIZE, (n, 1)),
        np.tile(SIGNS * SIZE / 2, (n, 1, 1)),
        np.full(n, SIZE[2]),
        np.full(n, was_lifted),
    )


def _state(root, box, hands=None, box_quat=None, root_yaw=0.0, contacts=(False, False), obj_vel=(0, 0, 0)):
    """One env: every body at ``root`` except the hands ([left, right]); pelvis heading ``root_yaw``."""
    bp = np.tile(np.asarray(root, float), (1, 15, 1))
    if hands is not None:
        bp[0, LEFT_HAND], bp[0, RIGHT_HAND] = hands
    q = np.tile(yaw_quat(np.array(root_yaw)), (1, 15, 1))
    z = np.zeros((1, 15, 3))
    bq = np.array([[1.0, 0, 0, 0]]) if box_quat is None else np.asarray(box_quat, float)[None]
    return BatchState(
        bp,
        q,
        z,
        z,
        np.zeros((1, 32)),
        np.zeros((1, 32)),
        np.asarray(box, float)[None],
        bq,
        np.asarray(obj_vel, float)[None],
        np.zeros((1, 3)),
        np.asarray(contacts, bool)[None],
        np.zeros(1, bool),
        np.zeros(1),
    )


def _reward(*args, **kw):
    r, terms = get_task("carry").reward(_state(*args, **kw), _ctx(1))
    return float(r[0]), {k: float(v[0]) for k, v in terms.items()}


def test_weights_sum_to_one():
    assert sum(CARRY_WEIGHTS.values()) == pytest.approx(1.0)


def test_lift_is_zero_at_rest_and_rises_linearly_to_the_target():
    for rise, want in ((0.0, 0.0), (0.05, 0.25), (0.1, 0.5), (LIFT_CLEARANCE, 1.0), (0.5, 1.0)):
        _, t = _reward((0.0, -0.5, 0.9), (0.0, 0.0, REST_Z + rise))
        assert t["lift"] == pytest.approx(want, abs=1e-9), rise


def test_tipping_the_box_onto_an_edge_is_not_a_lift():
    a = np.pi / 4  # 45° about x: the centre rises, the lowest edge stays on the floor
    quat = np.array([np.cos(a / 2), np.sin(a / 2), 0.0, 0.0])
    centre_z = (SIZE[1] * np.cos(a) + SIZE[2] * np.sin(a)) / 2  # resting on its lower edge
    box = (0.0, 0.0, centre_z)
    assert box_bottom_clearance(np.array([box]), quat[None], (SIGNS * SIZE / 2)[None])[0] == pytest.approx(
        0.0, abs=1e-12
    )
    _, t = _reward((0.0, -0.5, 0.9), box, box_quat=quat)
    assert t["lift"] == pytest.approx(0.0, abs=1e-12) and centre_z - REST_Z > 0.05


def test_hand_targets_are_the_side_faces_left_and_right_of_the_humanoid():
    box = np.array([[0.0, 0.0, REST_Z]])
    ident = np.array([[1.0, 0, 0, 0]])
    # facing +X: left hand on the +Y face, right hand on the -Y face
    t = side_face_targets(yaw_quat(np.array([0.0])), box, ident, SIZE[None])
    np.testing.assert_allclose(t[0, 0], [0, SIZE[1] / 2 + HAND_FACE_OFFSET, REST_Z], atol=1e-12)
    np.testing.assert_allclose(t[0, 1], [0, -SIZE[1] / 2 - HAND_FACE_OFFSET, REST_Z], atol=1e-12)
    # facing +Y: the person's left is -X, so the x faces are gripped
    t = side_face_targets(yaw_quat(np.array([np.pi / 2])), box, ident, SIZE[None])
    np.testing.assert_allclose(t[0, 0], [-SIZE[0] / 2 - HAND_FACE_OFFSET, 0, REST_Z], atol=1e-12)
    np.testing.assert_allclose(t[0, 1], [SIZE[0] / 2 + HAND_FACE_OFFSET, 0, REST_Z], atol=1e-12)
    # box yawed 90°: its x axis now points along world +Y, its x faces are the ones left/right of a +X-facing person
    t = side_face_targets(yaw_quat(np.array([0.0])), box, yaw_quat(np.array([np.pi / 2])), SIZE[None])
    np.testing.assert_allclose(t[0, 0], [0, SIZE[0] / 2 + HAND_FACE_OFFSET, REST_Z], atol=1e-12)


def test_hands_on_the_side_faces_beat_hands_on_the_centre_or_hanging():
    root, box = (-0.35, 0.0, 0.9), (0.0, 0.0, REST_Z)
    faces = side_face_targets(
        yaw_quat(np.array([0.0])), np.array([box]), np.array([[1.0, 0, 0, 0]]), SIZE[None]
    )[0]
    _, on_faces = _reward(root, box, hands=faces, contacts=(True, True))
    _, on_centre = _reward(root, box, hands=np.array([box, box]))
    _, hanging = _reward(root, box, hands=np.array([[-0.35, 0.2, 0.75], [-0.35, -0.2, 0.75]]))
    assert on_faces["hands"] == pytest.approx(1.0) and on_faces["grip"] == 1.0
    assert on_faces["hands"] > on_centre["hands"] > hanging["hands"] > 0.0
    _, one_hand = _reward(root, box, hands=faces, contacts=(True, False))
    assert one_hand["grip"] == 0.5
    _, far = _reward((-2.0, 0.0, 0.9), box, hands=faces, contacts=(True, True))
    assert far["hands"] == 0.0 and far["grip"] == 0.0  # outside HANDS_RADIUS


def test_stages_increase_the_reward():
    box = np.array([0.0, 0.0, REST_Z])
    faces = side_face_targets(yaw_quat(np.array([0.0])), box[None], np.array([[1.0, 0, 0, 0]]), SIZE[None])[0]
    lifted = box + [0, 0, LIFT_CLEARANCE]
    r_far, _ = _reward((-3.0, 0.0, 0.9), box)
    r_stand, t_stand = _reward((-0.35, 0.0, 0.9), box)  # the old local optimum: standing at the box
    r_grip, _ = _reward((-0.35, 0.0, 0.9), box, hands=faces, contacts=(True, True))
    r_held, t_held = _reward(
        (-0.35, 0.0, 0.9), lifted, hands=faces + [0, 0, LIFT_CLEARANCE], contacts=(True, True)
    )
    goal = np.array([2.0, 0.0, REST_Z])
    r_over, _ = _reward(
        (1.65, 0.0, 0.9),
        goal + [0, 0, LIFT_CLEARANCE],
        hands=faces + goal - box + [0, 0, LIFT_CLEARANCE],
        contacts=(True, True),
    )
    r_placed, t_placed = _reward((1.65, 0.0, 0.9), goal)
    assert r_far < r_stand < r_grip < r_held < r_over < r_placed
    assert t_stand["lift"] == 0.0 and r_stand < 0.3  # no longer a comfortable optimum
    assert t_held["lift"] == pytest.approx(1.0) and t_held["walk_pos"] == 1.0
    assert r_placed == pytest.approx(1.0) and t_placed["put_down"] == 1.0


def test_pushing_the_box_along_the_floor_earns_no_carry_reward():
    _, t = _reward((-0.4, 0.0, 0.9), (0.5, 0.0, REST_Z), obj_vel=(1.5, 0.0, 0.0))
    assert t["carry_pos"] == 0.0 and t["carry_vel"] == 0.0
    _, t = _reward((-0.4, 0.0, 0.9), (0.5, 0.0, REST_Z + 0.1), obj_vel=(1.5, 0.0, 0.0))
    assert t["carry_vel"] == pytest.approx(1.0)


def test_success_only_when_resting_at_the_goal():
    task, ctx = get_task("carry"), _ctx(1)
    assert task.success(_state((1.6, 0, 0.9), (2.05, 0.0, REST_Z)), ctx)[0]
    assert not task.success(_state((1.6, 0, 0.9), (2.05, 0.0, REST_Z + 0.2)), ctx)[0]
    assert not task.success(_state((1.6, 0, 0.9), (1.6, 0.0, REST_Z)), ctx)[0]


def test_hand_term_has_a_slope_for_a_standing_humanoid():
    """Hands hanging ≈ 0.9 m from the faces of a box on the floor: reaching 0.1 m closer must pay noticeably."""
    root, box = (-0.55, 0.0, 0.9), (0.0, 0.0, REST_Z)
    faces = side_face_targets(
        yaw_quat(np.array([0.0])), np.array([box]), np.array([[1.0, 0, 0, 0]]), SIZE[None]
    )[0]
    up = np.array([0.0, 0.0, 1.0])
    _, far = _reward(root, box, hands=faces + 0.9 * up)
    _, nearer = _reward(root, box, hands=faces + 0.8 * up)
    assert nearer["hands"] - far["hands"] > 0.04  # 0.053 here; exp(-5 d²) alone: 0.023


def test_a_once_lifted_box_back_on_the_floor_away_from_the_goal_is_a_drop():
    task = get_task("carry")
    resting, lifted = _state((0, 0, 0.9), (0.5, 0, REST_Z)), _state((0, 0, 0.9), (0.5, 0, REST_Z + 0.1))
    at_goal = _state((0, 0, 0.9), (2.0, 0.1, REST_Z))  # the goal is at x = 2 m
    yes, no = np.ones(1, bool), np.zeros(1, bool)

    def dropped(st, was):
        return task.drop_and_lift(st, _ctx(1), was)[0][0]

    assert (
        task.drop_and_lift(lifted, _ctx(1), no)[1][0] and not task.drop_and_lift(resting, _ctx(1), no)[1][0]
    )
    assert dropped(resting, yes)  # was lifted, now resting 1.5 m from the goal
    assert not dropped(resting, no)  # never lifted: the box simply waits to be picked up
    assert not dropped(lifted, yes)  # still in the air
    assert not dropped(at_goal, yes)  # put down at the goal: that is the task, not a drop
    assert not get_task("sit").drop_and_lift(resting, _ctx(1), yes)[0][0]  # fixed-object tasks never drop


def test_a_held_box_far_from_the_goal_is_pulled_towards_it():
    """Goal at x = 2 m; a lifted box 1.5 m away earns noticeably more carry reward 0.3 m closer."""
    z = REST_Z + LIFT_CLEARANCE
    _, far = _reward((0.1, 0.0, 0.9), (0.5, 0.0, z))
    _, nearer = _reward((0.4, 0.0, 0.9), (0.8, 0.0, z))
    assert nearer["carry_pos"] - far["carry_pos"] > 0.05


def test_reward_weight_overrides_reweight_the_same_terms():
    """``weights`` override some terms by name (the rest keep their defaults), renormalised to sum 1."""
    from padhoi.sim.tasks.base import resolve_reward_weights

    state, ctx = _state((-0.35, 0.0, 0.9), (0.0, 0.0, REST_Z + 0.1), contacts=(True, True)), _ctx(1)
    task = get_task("carry")
    r_default, terms = task.reward(state, ctx)
    assert r_default[0] == pytest.approx(sum(CARRY_WEIGHTS[k] * v[0] for k, v in terms.items()))
    over = {"walk_pos": 0.0, "walk_vel": 0.0, "carry_pos": 0.5}
    w = resolve_reward_weights(CARRY_WEIGHTS, over)
    assert sum(w.values()) == pytest.approx(1.0) and w["walk_pos"] == 0.0
    assert w["carry_pos"] / w["lift"] == pytest.approx(
        0.5 / CARRY_WEIGHTS["lift"]
    )  # unnamed terms keep their ratio
    r_over, terms_over = task.reward(state, ctx, over)
    assert r_over[0] == pytest.approx(sum(w[k] * v[0] for k, v in terms.items()))
    assert r_over[0] != pytest.approx(r_default[0])
    assert terms_over.keys() == terms.keys()
    with pytest.raises(ValueError, match=r"unknown reward term\(s\) \['carry'\]"):
        resolve_reward_weights(CARRY_WEIGHTS, {"carry": 1.0})
    with pytest.raises(ValueError, match="positive sum"):
        resolve_reward_weights({"pos": 0.7, "vel": 0.3}, {"pos": 0.0, "vel": 0.0})


def test_task_config_reward_weights_are_checked_against_the_task():
    from padhoi.sim.configuration_sim import default_task_config

    assert default_task_config("sit", reward_weights={"pos": 1.0}).reward_weights == {"pos": 1.0}
    with pytest.raises(ValueError, match=r"sit\.reward_weights: unknown reward term\(s\) \['put_down'\]"):
        default_task_config("sit", reward_weights={"put_down": 1.0})
    with pytest.raises(ValueError, match="climb.reward_weights"):
        default_task_config("climb", reward_weights={"foot": -1.0})


def test_put_down_pays_for_lowering_from_chest_height():
    """Over the goal, a box held at the chest (bottom 0.6 m up) earns more the lower it is, long before the paper's
    0.2 m band; resting on the floor earns 1; away from the goal lowering earns nothing."""
    goal = np.array([2.0, 0.0, REST_Z])
    over = [_reward((1.65, 0.0, 0.9), goal + [0, 0, h])[1]["put_down"] for h in (0.8, 0.6, 0.4, 0.2, 0.0)]
    assert all(b > a for a, b in itertools.pairwise(over))
    assert over[1] == pytest.approx(0.5 * 0.4) and over[-1] == pytest.approx(1.0)
    assert _reward((0.0, 0.0, 0.9), goal + [-1.0, 0, 0.3])[1]["put_down"] == 0.0


def test_a_box_pushed_into_the_goal_is_neither_rewarded_nor_a_success():
    task, goal = get_task("carry"), np.array([2.05, 0.0, REST_Z])
    state = _state((1.6, 0, 0.9), goal)
    assert task.success(state, _ctx(1, was_lifted=True))[0]
    assert not task.success(state, _ctx(1, was_lifted=False))[0]
    r_carried, t_carried = task.reward(state, _ctx(1, was_lifted=True))
    r_pushed, t_pushed = task.reward(state, _ctx(1, was_lifted=False))
    assert t_carried["put_down"][0] == 1.0 and t_pushed["put_down"][0] == 0.0
    assert r_pushed[0] < 0.5 < r_carried[0]
