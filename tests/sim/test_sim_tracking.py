"""DeepMimic-style tracking reward against the RSI clip: the reference map, the reward, early termination."""

import numpy as np
import pytest

from padhoi.sim.configuration_sim import SimConfig, default_task_config
from padhoi.sim.tracking import TRACKING_WEIGHTS, TrackingClip, TrackingState, tracking_reward, tracking_terms

CLIP = "omomo_demo:sub3_largebox_003"


def test_tracking_weights_sum_to_one_and_terms_peak_at_the_reference():
    assert abs(sum(TRACKING_WEIGHTS.values()) - 1.0) < 1e-12
    rng = np.random.default_rng(0)
    ref = {
        "joint_pos": rng.normal(size=(3, 28)),
        "joint_vel": rng.normal(size=(3, 28)),
        "body_pos": rng.normal(size=(3, 15, 3)),
        "obj_pos": rng.normal(size=(3, 3)),
    }
    exact = tracking_terms(ref["joint_pos"], ref["joint_vel"], ref["body_pos"], ref["obj_pos"], ref)
    np.testing.assert_allclose(tracking_reward(exact), 1.0)
    moved = tracking_terms(
        ref["joint_pos"] + 0.3, ref["joint_vel"], ref["body_pos"] + [0.0, 0.0, 0.2], ref["obj_pos"] + 0.5, ref
    )
    assert moved["velocity"].min() == 1.0
    for k in ("pose", "end_effector", "root", "object"):
        assert (moved[k] < 0.9).all(), k  # each term drops with its own error
    assert (tracking_reward(moved) < 0.5).all()


def test_reference_is_mapped_rigidly_into_the_env_world():
    """Clip frame → world: subtract the start frame's root xy, rotate by the start yaw, add the env's start xy and dz."""
    t = 5
    body = np.zeros((t, 15, 3))
    body[:, 0] = np.stack(
        [np.arange(t) * 0.1 + 2.0, np.full(t, 1.0), np.full(t, 0.9)], -1
    )  # root walks along +x
    clip = TrackingClip("c", np.zeros((t, 2)), np.zeros((t, 2)), body, body[:, 0] + [0.5, 0.0, 0.0])
    ts = TrackingState(2)
    ts.start(1, clip, frame=1, yaw=np.pi / 2, world_xy=np.array([-1.0, 3.0]), dz=0.02)
    assert ts.tracked.tolist() == [False, True]
    ref = ts.reference(
        np.array([1]), np.array([2])
    )  # clip frame 3: 0.2 m further along +x, i.e. +y in the world
    np.testing.assert_allclose(ref["body_pos"][0, 0], [-1.0, 3.2, 0.92], atol=1e-12)
    np.testing.assert_allclose(ref["obj_pos"][0], [-1.0, 3.7, 0.92], atol=1e-12)
    late = ts.reference(np.array([1]), np.array([50]))  # past the clip's end: its last frame is held
    np.testing.assert_allclose(late["body_pos"][0, 0], [-1.0, 3.3, 0.92], atol=1e-12)


@pytest.fixture(scope="module")
def iref(omomo_largebox):
    pytest.importorskip("holosoma_retargeting")
    from padhoi.sim.interaction_reference import InteractionReference
    from padhoi.sim.reference import load_interaction_records

    return InteractionReference(load_interaction_records([CLIP]), [omomo_largebox], SimConfig(num_threads=1))


def test_env_reference_matches_the_started_state_and_rewards_tracking(iref, omomo_largebox):
    """At reset a tracked env sits on its reference (pelvis, hands, box, joints); a clip-following first step earns
    a higher goal reward than a zero-offset one when tracking is mixed in, and losing the clip ends the episode."""
    from padhoi.sim.vec_env import BatchedHOISim

    c = iref.clips[0]
    frame = int(np.flatnonzero(c.valid & c.lifted & c.contacts.all(1))[10])
    tc = default_task_config("carry", rsi_prob=1.0, tracking_weight=1.0)
    env = BatchedHOISim(
        "carry",
        2,
        [omomo_largebox],
        SimConfig(num_threads=1, physics_backend="serial"),
        tc,
        seed=4,
        reset_state_fn=lambda r: iref.state_at(0, frame),
    )
    env.reset()
    assert env.tracking.tracked.all()
    idx = np.arange(2)
    ref = env.tracking.reference(idx, np.zeros(2, int))
    st = env.state
    np.testing.assert_allclose(
        st.body_pos, ref["body_pos"], atol=0.02
    )  # FK of the clip frame, placed like the env
    np.testing.assert_allclose(st.obj_pos, ref["obj_pos"], atol=0.03)
    np.testing.assert_allclose(st.joint_pos, ref["joint_pos"], atol=1e-6)
    r0 = tracking_reward(tracking_terms(st.joint_pos, st.joint_vel, st.body_pos, st.obj_pos, ref))
    assert (r0 > 0.6).all()
    # the clip's own next pose as PD targets, against a pose far from the clip
    nxt = iref.tracking[0].joint_pos[frame + 1]
    follow = np.tile((nxt - env.spec.default_pose) / env.spec.action_scale(env.sim.action_scale), (2, 1))
    _, _, _, inf_follow = env.step(follow)
    env.reset()
    _, _, _, inf_away = env.step(np.ones((2, env.num_actions)))
    assert min(i["task_reward"] for i in inf_follow) > max(i["task_reward"] for i in inf_away)
    # early termination: a tight error bound ends the episode as a failure (no bootstrap)
    strict = BatchedHOISim(
        "carry",
        1,
        [omomo_largebox],
        SimConfig(num_threads=1, physics_backend="serial"),
        tc.model_copy(update={"tracking_max_error_m": 0.05}),
        seed=4,
        reset_state_fn=lambda r: iref.state_at(0, frame),
    )
    strict.reset()
    for _ in range(30):
        _, _, done, infos = strict.step(np.ones((1, strict.num_actions)))
        if done[0]:
            break
    assert done[0] and infos[0]["lost_track"] and infos[0]["TimeLimit.truncated"] is False
    # without tracking the goal reward is the task's alone
    plain = BatchedHOISim(
        "carry",
        2,
        [omomo_largebox],
        SimConfig(num_threads=1, physics_backend="serial"),
        tc.model_copy(update={"tracking_weight": 0.0}),
        seed=4,
        reset_state_fn=lambda r: iref.state_at(0, frame),
    )
    plain.reset()
    _, _, _, inf_plain = plain.step(follow)
    state, ctx = plain.state, plain.context()
    want, _ = plain.task.reward(state, ctx, None)
    np.testing.assert_allclose([i["task_reward"] for i in inf_plain], want)
