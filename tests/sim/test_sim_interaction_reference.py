"""Object-aware RSI from the OMOMO demo clip: conversion, placement, physics check, reset hook."""

import mujoco
import numpy as np
import pytest

from padhoi.body.constants import HUMANOID_BODY_NAMES
from padhoi.geometry import rotations as rot
from padhoi.sim.configuration_sim import SimConfig, default_task_config
from padhoi.sim.scene import EpisodeLayout, Scene, SceneObject, box_object

pytest.importorskip("holosoma_retargeting")
CLIP = "omomo_demo:sub3_largebox_003"


@pytest.fixture(scope="module")
def largebox(omomo_largebox) -> SceneObject:
    return omomo_largebox


@pytest.fixture(scope="module")
def records():
    from padhoi.sim.reference import load_interaction_records

    return load_interaction_records([CLIP])


@pytest.fixture(scope="module")
def iref(records, largebox):
    from padhoi.sim.interaction_reference import InteractionReference

    return InteractionReference(records, [largebox], SimConfig(num_threads=1))


def _hand_distances(scene: Scene) -> np.ndarray:
    """(2,) signed distance (m) of the left/right hand geoms to the object's surface (< 0: overlap)."""
    m, d = scene.model, scene.data
    out = []
    for name in ("left_hand", "right_hand"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        out.append(min(mujoco.mj_geomDistance(m, d, g, int(og), 1.0, np.zeros(6)) for og in scene.obj_geoms))
    return np.array(out)


def _place(scene: Scene, st, xy=(0.4, -0.3), yaw=0.7) -> None:
    lay = EpisodeLayout(
        np.asarray(xy, float), yaw, np.zeros(3), 0.0, np.zeros(3), scene.obj.mass_kg, scene.obj.friction
    )
    scene.reset(lay, st.qpos, st.qvel, st.object_state())


def test_smpl22_conversion_puts_humanoid_hands_at_the_mocap_wrists(records):
    """Arms follow the person (rest-pose correction): hand bodies near the wrists relative to the pelvis."""
    from padhoi.sim.reference import ReferenceMotion, smpl22_to_humanoid15

    rec = records[0]
    ref = ReferenceMotion([smpl22_to_humanoid15(rec)], SimConfig(num_threads=1))
    pb = ref.clips[0]
    lh, rh = HUMANOID_BODY_NAMES.index("left_hand"), HUMANOID_BODY_NAMES.index("right_hand")
    sim = pb.body_pos[:, [lh, rh]] - pb.body_pos[:, :1]
    mocap = rec.joints[:, [20, 21]] - rec.joints[:, :1]
    err = np.linalg.norm(sim - mocap, axis=-1)
    assert np.median(err) < 0.2, np.median(err)  # measured 0.13 (bone lengths differ); arms unrotated: 0.84


def test_sampled_contact_frame_puts_both_hands_on_the_box(iref, largebox):
    c = iref.clips[0]
    held = np.flatnonzero(c.valid & c.contacts.all(1) & c.lifted)
    assert len(held) > 20
    scene = Scene(SimConfig(num_threads=1), largebox, fixed=False)
    for k in held[:: max(1, len(held) // 6)]:
        st = iref.state_at(0, int(k))
        assert st.object_id == "omomo_largebox" and st.lifted and np.allclose(st.qpos[:2], 0.0)
        _place(scene, st)
        dist = _hand_distances(scene)
        assert np.all(np.abs(dist) < 0.1), (k, dist)
        # rigid re-anchoring: the object is where the state says, relative to the humanoid
        rel_world = scene.data.qpos[scene.obj_qpos_adr : scene.obj_qpos_adr + 2] - scene.data.qpos[:2]
        assert np.linalg.norm(rel_world) == pytest.approx(np.linalg.norm(st.obj_pos[:2]), abs=1e-6)


def test_sampled_states_survive_30_control_steps_of_zero_offset_pd(iref, largebox):
    cfg = SimConfig(num_threads=1)
    scene = Scene(cfg, largebox, fixed=False)
    m, d = scene.model, scene.data
    rng = np.random.default_rng(3)
    for _ in range(6):
        st = iref.sample_state(rng)
        _place(scene, st)
        ctrl = d.ctrl.copy()
        for _ in range(30):
            d.ctrl[:] = ctrl
            for _ in range(cfg.substeps):
                mujoco.mj_step(m, d)
        warn = sum(
            d.warning[w].number
            for w in (
                mujoco.mjtWarning.mjWARN_BADQACC,
                mujoco.mjtWarning.mjWARN_BADQVEL,
                mujoco.mjtWarning.mjWARN_BADQPOS,
            )
        )
        assert warn == 0 and np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
        assert np.abs(d.qvel).max() < 100.0  # rad/s or m/s: no blow-up
        assert 0.0 < d.qpos[scene.obj_qpos_adr + 2] < 2.0  # the box stays in the scene


def test_physics_check_rejects_deep_penetration(records, largebox):
    """A tolerance no state can meet leaves no valid frame: the check really rejects."""
    from padhoi.sim.interaction_reference import InteractionReference

    with pytest.raises(RuntimeError, match="no clip frame passed"):
        InteractionReference(records, [largebox], SimConfig(num_threads=1), max_limb_penetration_m=-1.0)


def test_reset_hook_uses_the_clip_object_at_the_layout_position(iref, largebox):
    from padhoi.sim.vec_env import BatchedHOISim

    objs = [box_object((0.35, 0.35, 0.35), object_id="small"), largebox]
    tc = default_task_config("carry").model_copy(update={"rsi_prob": 1.0})
    env = BatchedHOISim(
        "carry",
        4,
        objs,
        SimConfig(num_threads=1, physics_backend="serial"),
        tc,
        seed=1,
        reset_state_fn=iref.sample_state,
    )
    env.reset()
    assert env.rsi_object.all() and all(env.objects[k].object_id == "omomo_largebox" for k in env.obj_index)
    st = env.state
    assert np.allclose(st.obj_pos[:, :2], 0.0, atol=1e-6)  # goal stays sampled around the box as usual
    assert np.all(np.linalg.norm(env.goal[:, :2], axis=1) > 0.0)
    a = np.zeros((4, env.num_actions))
    for _ in range(5):
        _, _, done, infos = env.step(a)
    assert not env._unstable.any()
    # humanoid-only RSI still works with the same hook, and never picks the clip's object by itself
    env2 = BatchedHOISim(
        "carry",
        2,
        objs[:1],
        SimConfig(num_threads=1, physics_backend="serial"),
        tc,
        seed=1,
        reset_state_fn=lambda rng: (iref.state_at(0, 0).qpos, iref.state_at(0, 0).qvel),
    )
    env2.reset()
    assert not env2.rsi_object.any()
    env3 = BatchedHOISim(
        "carry",
        1,
        objs[:1],
        SimConfig(num_threads=1, physics_backend="serial"),
        tc,
        seed=1,
        reset_state_fn=iref.sample_state,
    )
    with pytest.raises(ValueError, match="not among this env's objects"):
        env3.reset()


def test_rsi_episode_reports_lifted_fraction(iref, largebox):
    from padhoi.sim.vec_env import BatchedHOISim

    c = iref.clips[0]
    k = int(np.flatnonzero(c.valid & c.lifted & c.contacts.all(1))[0])
    tc = default_task_config("carry").model_copy(update={"rsi_prob": 1.0, "episode_frames": 6})
    env = BatchedHOISim(
        "carry",
        1,
        [largebox],
        SimConfig(num_threads=1, physics_backend="serial"),
        tc,
        seed=0,
        reset_state_fn=lambda rng: iref.state_at(0, k),
    )
    env.reset()
    infos = None
    for _ in range(6):
        _, _, done, infos = env.step(np.zeros((1, env.num_actions)))
    assert done[0] and infos[0]["rsi_object"] == 1.0
    assert 0.0 < infos[0]["rsi_lift_frac"] <= 1.0  # started held 0.5+ m up: lifted at least the first frames


def test_held_out_clip_is_refused():
    from padhoi.rl.configuration_rl import TaskTrainConfig
    from padhoi.sim.reference import load_interaction_records

    with pytest.raises(ValueError, match="held out"):
        load_interaction_records(["omomo_demo:sub10_largebox_049"])
    with pytest.raises(ValueError, match="held out"):
        TaskTrainConfig(rsi_clips=("omomo_demo:sub10_largebox_049",))
    with pytest.raises(ValueError, match="held out"):
        TaskTrainConfig(reference_clips=("walk", "omomo_demo:sub10_largebox_049"))
    with pytest.raises(ValueError, match="omomo_demo:<clip>"):
        load_interaction_records(["sub3_largebox_003"])


def test_load_reference_adds_mocap_amp_transitions_and_object_rsi(largebox):
    from padhoi.rl.training_reference import load_reference
    from padhoi.sim.rsi_state import InteractionState

    sim = SimConfig(num_threads=1)
    walk = load_reference(sim, ("walk",))
    both = load_reference(sim, ("walk", CLIP), (CLIP,), 0.5, [largebox], "carry")
    assert both.transitions.shape[1] == walk.transitions.shape[1]
    assert len(both.transitions) - len(walk.transitions) == 195  # 196-frame clip: 195 pairs
    rng = np.random.default_rng(0)
    kinds = [isinstance(both.sample_state(rng), InteractionState) for _ in range(200)]
    assert 0.35 < np.mean(kinds) < 0.65  # rsi_clip_frac 0.5
    yaw = rot.heading_angle(both.sample_state(np.random.default_rng(1))[0][3:7]) if not kinds[0] else 0.0
    assert np.isfinite(yaw)


def test_held_only_rsi_starts_with_the_box_in_both_hands_and_a_drop_ends_the_episode(iref, largebox):
    """``held_only`` draws only held-and-lifted frames; with ``terminate_on_drop`` the zero-action humanoid
    (no squeeze) lets the box fall and the episode ends as a failure (terminal, not a truncation)."""
    from padhoi.sim.vec_env import BatchedHOISim

    c = iref.clips[0]
    held = set(np.flatnonzero(c.valid & c.lifted & c.contacts.all(1)).tolist())
    assert held and len(held) < c.valid.sum()
    rng = np.random.default_rng(0)
    assert all(iref.sample_state(rng, held_only=True).frame in held for _ in range(40))
    assert not all(iref.sample_state(rng).frame in held for _ in range(40))
    tc = default_task_config("carry").model_copy(
        update={
            "rsi_prob": 1.0,
            "episode_frames": 120,
            "terminate_on_drop": True,
            "goal_distance": (2.0, 2.5),
        }
    )
    env = BatchedHOISim(
        "carry",
        2,
        [largebox],
        SimConfig(num_threads=1, physics_backend="serial"),
        tc,
        seed=0,
        reset_state_fn=lambda r: iref.sample_state(r, held_only=True),
    )
    env.reset()
    ended = None
    for t in range(120):
        _, _, done, infos = env.step(np.zeros((2, env.num_actions)))
        if done.any():
            ended = (t, infos[int(np.flatnonzero(done)[0])])
            break
    assert ended is not None and ended[0] < 119
    info = ended[1]
    assert (
        info["dropped"] and not info["fell"]
    )  # measured: the box is on the floor after 11 frames, upright humanoid
    assert info["TimeLimit.truncated"] is False


def test_clip_goal_is_the_clips_own_put_down_spot(iref, largebox):
    """``rsi_clip_goal``: a start from a clip frame before the put-down gets the clip's settled put-down spot as the
    goal, placed like the box (same relative offset, rotated with the layout); frames after it keep a sampled goal."""
    from padhoi.sim.vec_env import BatchedHOISim

    c = iref.clips[0]
    held = np.flatnonzero(c.valid & c.lifted & c.contacts.all(1))
    down = c.put_down_frame(int(held[0]))
    assert down is not None and down > held[-1] and not c.lifted[down]
    assert c.put_down_frame(len(c.lifted) - 1) is None  # nothing is set down after the last frame
    frame = int(held[len(held) // 2])
    st = iref.state_at(0, frame)
    want = np.linalg.norm(st.put_down_pos[:2] - st.obj_pos[:2])
    assert 0.3 < want < 2.5  # the clip carries the box ~2 m
    tc = default_task_config("carry", rsi_prob=1.0, rsi_clip_goal=True)
    env = BatchedHOISim(
        "carry",
        2,
        [largebox],
        SimConfig(num_threads=1, physics_backend="serial"),
        tc,
        seed=3,
        reset_state_fn=lambda r: iref.state_at(0, frame),
    )
    env.reset()
    got = np.linalg.norm(env.goal[:, :2] - env.state.obj_pos[:, :2], axis=1)
    np.testing.assert_allclose(
        got, want, atol=0.05
    )  # (the box starts where the clip holds it, up to the reset's settling)
    assert np.allclose(env.goal[:, 2], largebox.extents[2] / 2)
    sampled = BatchedHOISim(
        "carry",
        2,
        [largebox],
        SimConfig(num_threads=1, physics_backend="serial"),
        tc.model_copy(update={"rsi_clip_goal": False, "goal_distance": (2.9, 3.0)}),
        seed=3,
        reset_state_fn=lambda r: iref.state_at(0, frame),
    )
    sampled.reset()
    assert np.all(np.linalg.norm(sampled.goal[:, :2], axis=1) > 2.8)


def test_lowering_phase_starts_are_held_frames_just_before_the_put_down(iref):
    from padhoi.sim.interaction_reference import PUT_DOWN_LEAD_FRAMES

    c = iref.clips[0]
    rng = np.random.default_rng(5)
    frames = {iref.sample_state(rng, lowering_only=True).frame for _ in range(60)}
    held = set(np.flatnonzero(c.valid & c.lifted & c.contacts.all(1)).tolist())
    assert frames and frames <= held
    last_held = max(np.flatnonzero(c.lifted[: c.put_down_frame(min(held))]))
    assert all(last_held - k < PUT_DOWN_LEAD_FRAMES for k in frames)  # within 1 s of setting the box down
    st = iref.sample_state(rng, lowering_only=True)
    assert np.linalg.norm(st.put_down_pos[:2] - st.obj_pos[:2]) < 0.6  # the box is nearly there
