"""Authored sit reference (padhoi.sim.authored): planted feet by leg IK, playback check, RSI at the chair, PD playback."""

import mujoco
import numpy as np
import pytest

from padhoi.body.constants import HUMANOID_ANKLE_HEIGHT, HUMANOID_BODY_INDEX
from padhoi.sim.authored import AuthoredReference, author_sit_down, author_stand_up, leg_ik
from padhoi.sim.configuration_sim import SimConfig, default_task_config
from padhoi.sim.mjcf import humanoid_mjcf, humanoid_spec
from padhoi.sim.scene import box_object
from padhoi.sim.tasks import fallback_objects
from padhoi.sim.vec_env import make_vec_env

CHAIRS = fallback_objects("sit")[:3]


def test_leg_ik_reaches_targets_and_bends_the_knee_forward():
    hip = np.array([[0.0, 0.5], [0.0, 0.8], [0.1, 0.6]])
    ankle = np.array([[0.4, 0.06], [0.0, 0.06], [0.5, 0.06]])
    thigh, shin, err = leg_ik(hip, ankle)
    l1, l2 = 0.421546, 0.40987
    knee = hip + l1 * np.stack([-np.sin(thigh), -np.cos(thigh)], 1)
    foot = knee + l2 * np.stack([-np.sin(shin), -np.cos(shin)], 1)
    assert np.abs(foot - ankle).max() < 1e-6 and err.max() < 1e-9
    assert (shin - thigh >= 0).all()  # knee flexion is positive (the knee points forward)


def test_sit_down_feet_stay_planted_in_mujoco_kinematics_and_the_seated_pose_bends_hips_and_knees():
    clip = author_sit_down(CHAIRS[0])
    m = mujoco.MjModel.from_xml_string(humanoid_mjcf(SimConfig()))
    d = mujoco.MjData(m)
    spec = humanoid_spec(SimConfig())
    feet = [1 + HUMANOID_BODY_INDEX[n] for n in ("right_foot", "left_foot")]
    pos = []
    for q in clip.qpos:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos.append(d.xpos[feet].copy())
    pos = np.array(pos)
    assert np.abs(pos[..., 2] - HUMANOID_ANKLE_HEIGHT).max() < 1e-6  # ankles on the floor in every frame
    assert np.abs(pos[..., :2] - pos[:1, :, :2]).max() < 1e-6  # and they never slide
    j = {n: i for i, n in enumerate(spec.joint_names)}
    seated, standing = clip.qpos[clip.seated_from, 7:], clip.qpos[0, 7:]
    assert -2.0 < seated[j["right_thigh_y"]] < -1.2  # hip flexed ~70-115 deg
    assert 1.1 < seated[j["right_shin_y"]] < 2.0  # knee bent ~65-115 deg
    assert abs(standing[j["right_shin_y"]]) < 0.35 and abs(standing[j["right_thigh_y"]]) < 0.35
    up = author_stand_up(CHAIRS[0])
    assert np.allclose(up.qpos[0], clip.qpos[clip.seated_from]) and np.allclose(up.qpos[-1], clip.qpos[0])


def test_playback_check_of_the_fallback_chairs():
    ref = AuthoredReference(CHAIRS)
    man = ref.manifest()
    assert {r["source"] for r in man["clips"]} == {"authored"} and len(man["clips"]) == 2 * len(CHAIRS)
    w = man["worst"]
    assert w["max_object_penetration_m"] <= 0.011 and w["max_floor_penetration_m"] <= 1e-6
    assert w["max_joint_limit_excess_rad"] == 0.0 and w["max_foot_skate_m"] < 1e-6
    assert w["seated_hold_drift_m"] < 0.05  # the seated pose holds under zero-offset PD for 1 s
    assert not any(r["seated_hold_fell"] == 1.0 for r in man["clips"])


def test_authored_reference_needs_chairs_and_known_clips():
    with pytest.raises(ValueError, match="chairs"):
        AuthoredReference([box_object((0.4, 0.4, 0.4))])
    with pytest.raises(ValueError, match="unknown"):
        AuthoredReference(CHAIRS, clips=("cartwheel",))


def test_rsi_from_the_clip_places_the_humanoid_at_the_chair_and_pd_playback_sits():
    """Object-aware RSI on a fixed chair (any chair yaw): the env's start is the clip frame relative to the chair;
    feeding the clip's joint angles as PD targets seats every env, and the strict sit condition holds."""
    ref = AuthoredReference(CHAIRS, clips=("sit_down",))
    tc = default_task_config("sit", rsi_prob=1.0)
    env = make_vec_env(
        "sit",
        6,
        objects=CHAIRS,
        sim=SimConfig(num_threads=1),
        task_config=tc,
        seed=4,
        reset_state_fn=ref.sample_state,
    )
    env.reset()
    sim = env.sim
    idx = np.arange(6)
    r0 = sim.tracking.reference(idx, np.zeros(6, int))
    assert np.abs(r0["body_pos"][:, 0] - sim.state.body_pos[:, 0]).max() < 1e-6
    assert (
        np.abs(r0["obj_pos"] - sim.state.obj_pos).max() < 1e-6
    )  # the clip's chair is where the scene's chair is
    spec = sim.spec
    for _ in range(60):
        r = sim.tracking.reference(idx, sim.frame)
        _, _, done, infos = env.step(
            np.clip((r["joint_pos"] - spec.default_pose) / spec.action_scale(1.0), -1, 1)
        )
        assert not done.any()
    assert all(i["success"] for i in infos)
    assert (sim.strict_best >= 26).all() and (sim.strict_best >= 30).sum() >= 3
    env.close()


def test_viz_motion_renders_an_authored_clip_with_its_chair_and_a_strip(tmp_path):
    from typer.testing import CliRunner

    from padhoi.viz.cli import app
    from padhoi.viz.mujoco_render import gl_backend

    if gl_backend() == "matplotlib":
        pytest.skip("no GL backend (EGL/OSMesa) on this machine")
    out = tmp_path / "sit.mp4"
    res = CliRunner().invoke(app, ["motion", "authored:sit_down", "--out", str(out), "--size", "96"])
    assert res.exit_code == 0, res.output
    import imageio.v2 as imageio

    strip = imageio.imread(tmp_path / "sit_strip.png")
    assert out.stat().st_size > 0 and strip.shape == (96, 8 * 96, 3) and strip.std() > 5  # not a blank image
    bad = CliRunner().invoke(app, ["motion", "authored:cartwheel", "--out", str(out)])
    assert bad.exit_code != 0 and "authored:sit_down" in bad.output


def test_tracking_trigger_starts_the_sit_down_reference_when_the_pose_is_reached():
    """tracking_trigger_m: an episode that did not start from a clip starts tracking its chair's sit_down clip once the
    humanoid stands where the clip begins (here: put there by RSI, then untracked); one far away stays untracked."""
    ref = AuthoredReference(CHAIRS[:1], clips=("sit_down",))
    start = ref.state_at(0, 0)
    tc = default_task_config("sit", rsi_prob=1.0, tracking_trigger_m=0.15)
    env = make_vec_env(
        "sit",
        1,
        objects=CHAIRS[:1],
        sim=SimConfig(num_threads=1),
        task_config=tc,
        seed=2,
        reset_state_fn=lambda rng: start,
    )
    env.reset()
    sim = env.sim
    sim.tracking.start(0, None)  # as if the episode had walked here
    sim.tracking_triggers = {CHAIRS[0].object_id: start}
    pelvis = sim.state.body_pos[0, 0].copy()
    env.step(np.clip((start.qpos[7:] - sim.spec.default_pose) / sim.spec.action_scale(1.0), -1, 1)[None])
    assert sim.tracking.tracked[0]
    ref_now = sim.tracking.reference(np.arange(1), sim.frame)
    assert (
        np.linalg.norm(ref_now["body_pos"][0, 0, :2] - pelvis[:2]) < 0.02
    )  # the clip's frame 0, at the chair
    far = make_vec_env(
        "sit",
        1,
        objects=CHAIRS[:1],
        sim=SimConfig(num_threads=1),
        task_config=default_task_config("sit", tracking_trigger_m=0.15),
        seed=2,
    )
    far.reset()
    far.sim.tracking_triggers = {CHAIRS[0].object_id: start}
    far.step(np.zeros((1, far.sim.num_actions), np.float32))
    assert not far.sim.tracking.tracked[0]  # 1-3 m away: no trigger
    env.close()
    far.close()
