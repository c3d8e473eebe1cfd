"""Climb mocap reference (padhoi.sim.climb_reference): IK, climb segmentation and platform placement.

Fixture: joint positions made by forward kinematics of a known humanoid motion that stands on the floor, steps onto a
0.2 m box (right foot, then left) and stands on it, turned and moved in the world like a mocap take. IK must give the
positions back, segmentation must find the one climb and its height, and the reference must stand the humanoid on the
matching platform."""

import mujoco
import numpy as np
import pytest

from padhoi.body.constants import (
    HUMANOID_ANKLE_HEIGHT,
    HUMANOID_BODY_INDEX,
    HUMANOID_FOOT_BODIES,
)
from padhoi.geometry.rotations import quat_mul, quat_rotate, yaw_quat
from padhoi.motion.record import MotionRecord
from padhoi.sim.authored import leg_ik
from padhoi.sim.climb_reference import ClimbMocapReference
from padhoi.sim.climb_segmentation import find_climbs, leg_scale
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.humanoid_ik import HumanoidIK
from padhoi.sim.rsi_state import InteractionState
from padhoi.sim.scene import box_object

STEP = 0.2  # m, box height of the fixture
YAW, SHIFT = 0.7, np.array([2.0, -1.0, 0.0])  # the fixture's world placement (rad, m)
A = HUMANOID_ANKLE_HEIGHT
# keyframes (t s, pelvis x, pelvis z, right ankle x, right ankle z, left ankle x, left ankle z); box edge at x = 0
KEYS = np.array(
    [
        (0.0, -0.30, 0.86, -0.30, A, -0.30, A),
        (1.5, -0.30, 0.86, -0.30, A, -0.30, A),
        (2.1, -0.15, 0.85, 0.20, STEP + A, -0.30, A),  # right foot up (arc below)
        (2.6, -0.10, 0.85, 0.20, STEP + A, -0.30, A),  # weight shift
        (3.2, 0.12, 0.98, 0.20, STEP + A, 0.20, STEP + A),  # left foot up
        (3.8, 0.20, 1.06, 0.20, STEP + A, 0.20, STEP + A),  # stand up on top
        (5.3, 0.20, 1.06, 0.20, STEP + A, 0.20, STEP + A),
    ]
)
SWINGS = {"right": (1.5, 2.1), "left": (2.6, 3.2)}  # s, foot lifted by an arc of ARC m between these
ARC = 0.2


def _interp(t: np.ndarray, col: int) -> np.ndarray:
    """Smoothstep interpolation of keyframe column ``col`` at times ``t``."""
    times = KEYS[:, 0]
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    u = np.clip((t - times[seg]) / (times[seg + 1] - times[seg]), 0, 1)
    s = u * u * (3 - 2 * u)
    return KEYS[seg, col] + s * (KEYS[seg + 1, col] - KEYS[seg, col])


def _fixture_qpos(spec) -> np.ndarray:
    """(T, 7+A) qpos of the step-up at 30 fps, facing +X, feet flat (planar two-link leg IK), arms down."""
    t = np.arange(0.0, KEYS[-1, 0] + 1e-9, 1 / 30)
    j = {n: i for i, n in enumerate(spec.joint_names)}
    q = np.zeros((len(t), 7 + spec.num_actions))
    q[:, 0], q[:, 2], q[:, 3] = _interp(t, 1), _interp(t, 2), 1.0
    hip = np.stack([q[:, 0], q[:, 2]], 1)
    for side, (cx, cz) in (("right", (3, 4)), ("left", (5, 6))):
        ankle = np.stack([_interp(t, cx), _interp(t, cz)], 1)
        t0, t1 = SWINGS[side]
        ankle[:, 1] += ARC * np.sin(np.pi * np.clip((t - t0) / (t1 - t0), 0, 1))
        thigh, shin, err = leg_ik(hip, ankle)
        assert err.max() < 1e-6, "fixture keyframes out of the legs' reach"
        q[:, 7 + j[f"{side}_thigh_y"]] = thigh
        q[:, 7 + j[f"{side}_shin_y"]] = shin - thigh
        q[:, 7 + j[f"{side}_foot_y"]] = -shin
    for side in ("right", "left"):
        q[:, 7 + j[f"{side}_lower_arm"]] = -0.3
    # place it in the world like a mocap take: turned by YAW about z, moved by SHIFT
    q[:, :3] = quat_rotate(np.broadcast_to(yaw_quat(np.array(YAW)), (len(t), 4)), q[:, :3]) + SHIFT
    q[:, 3:7] = quat_mul(np.broadcast_to(yaw_quat(np.array(YAW)), (len(t), 4)), q[:, 3:7])
    return q


@pytest.fixture(scope="module")
def fixture():
    """(ik, true qpos (T, 7+A), joints-only MotionRecord with SMPL-24 joints made by FK of that qpos)."""
    ik = HumanoidIK(SimConfig())
    qpos = _fixture_qpos(ik.spec)
    pts = np.zeros((len(qpos), len(ik.body), 3))
    for k, q in enumerate(qpos):
        ik.data.qpos[:] = q
        mujoco.mj_kinematics(ik.model, ik.data)
        pts[k] = ik.points()
    joints = np.repeat(pts[:, :1], 24, axis=1)  # joints no IK target uses: at the pelvis
    joints[:, ik.smpl] = pts
    rec = MotionRecord(
        name="synthetic/box_step",
        fps=30.0,
        skeleton="smpl22",
        root_trans=joints[:, 0],
        joints=joints,
        task="climb",
        meta={"joints_only": True},
    )
    return ik, qpos, rec


def test_ik_recovers_the_fk_positions_of_a_known_motion(fixture):
    ik, qpos, rec = fixture
    joints = np.asarray(rec.joints, float)
    assert abs(leg_scale(joints) - 1.0) < 1e-3  # same skeleton: no scaling
    res = ik.solve(ik.targets(joints), iters=4, joints0=joints[0])
    assert res.body_error.mean() < 0.01 and res.body_error.max() < 0.03, (
        res.body_error.mean(),
        res.body_error.max(),
    )
    pos, _ = ik.forward(res.qpos)
    true, _ = ik.forward(qpos)
    feet = list(HUMANOID_FOOT_BODIES)
    assert np.abs(pos[:, feet] - true[:, feet]).max() < 0.02
    lo, hi = ik.spec.joint_range[:, 0], ik.spec.joint_range[:, 1]
    assert (res.qpos[:, 7:] >= lo - 1e-9).all() and (res.qpos[:, 7:] <= hi + 1e-9).all()


def test_segmentation_finds_the_one_climb_and_its_step_height(fixture):
    _, _, rec = fixture
    events = find_climbs(np.asarray(rec.joints, float))
    assert len(events) == 1 and not events[0].reason
    ev = events[0]
    assert abs(ev.step_m - STEP) < 0.03, ev.step_m
    t = np.arange(rec.num_frames) / 30
    assert abs(t[ev.lift] - SWINGS["right"][0]) < 0.15  # the lead (right) foot leaves the floor
    assert (
        abs(t[ev.blend0] - SWINGS["left"][0]) < 0.15 and abs(t[ev.blend1] - SWINGS["left"][1]) < 0.15
    )  # trailing foot
    assert t[ev.top] > SWINGS["left"][0]
    assert ev.start < ev.lift < ev.blend0 < ev.blend1 <= ev.stop


def test_reference_stands_the_humanoid_on_the_matching_platform(fixture):
    _, _, rec = fixture
    objects = [
        box_object((1.0, 1.0, 0.35), object_id="p35", family="platform"),
        box_object((1.0, 1.0, 0.21), object_id="p21", family="platform"),
        box_object((0.3, 0.3, 0.3), object_id="carry_box", family="box"),
    ]
    ref = ClimbMocapReference(objects, clips=[rec])
    assert [s.name for s in ref.segments] == ["synthetic/box_step#0"] and ref.segments[0].object_id == "p21"
    row = ref.manifest()["clips"][0]
    assert abs(row["step_height_m"] - STEP) < 0.03 and row["platform_top_m"] == pytest.approx(0.21)
    assert row["ik_mean_error_m"] < 0.01 and row["ik_max_error_m"] < 0.03
    assert row["max_object_penetration_m"] < 0.02 and row["max_floor_penetration_m"] < 0.02
    assert row["max_foot_skate_m"] < 0.03
    seg = ref.segments[0]
    top = np.flatnonzero(seg.top_frames)
    assert len(top) > 30  # the final stand on the box
    feet = [HUMANOID_BODY_INDEX["right_foot"], HUMANOID_BODY_INDEX["left_foot"]]
    for frame in (int(top[0]), int(top[-1])):
        st = ref.state_at(0, frame)
        assert isinstance(st, InteractionState) and st.object_id == "p21"
        assert np.allclose(st.qpos[:2], 0.0) and np.allclose(st.obj_quat, [1, 0, 0, 0])
        assert st.obj_pos[2] == pytest.approx(0.105)
        body = ref.tracking[0].body_pos[frame] - np.append(
            ref.tracking[0].body_pos[frame, 0, :2], 0.0
        )  # root xy at 0
        rel = body[feet] - st.obj_pos
        assert (np.abs(rel[:, :2]) < 0.5).all(), rel  # over the top surface
        assert np.abs(body[feet, 2] - (0.21 + HUMANOID_ANKLE_HEIGHT)).max() < 0.03
    # the first frame stands on the floor in front of the platform, facing it (+X of the clip frame)
    st0 = ref.state_at(0, 0)
    body0 = ref.tracking[0].body_pos[0]
    assert (body0[feet, 0] < st0.obj_pos[0] + body0[0, 0] - 0.5).all()
    assert np.abs(body0[feet, 2] - HUMANOID_ANKLE_HEIGHT).max() < 0.02
    assert np.allclose(ref.tracking[0].obj_pos, seg.obj_pos)


def test_sample_state_and_amp_interface(fixture):
    _, _, rec = fixture
    ref = ClimbMocapReference([box_object((1.0, 1.0, 0.2), object_id="p20", family="platform")], clips=[rec])
    st = ref.sample_state(
        np.random.default_rng(0), held_only=True
    )  # extra keywords of the trainer are ignored
    n = len(ref.motion.clips[0].qpos)
    assert st.reference is ref.tracking[0] and st.reference.num_frames == n and 0 <= st.frame < n
    assert st.qpos.shape == (7 + ref.ik.spec.num_actions,) and st.qvel.shape == (6 + ref.ik.spec.num_actions,)
    pairs = ref.amp_transitions()
    assert pairs.ndim == 3 and pairs.shape[:2] == (n - 1, 2)
    man = ref.manifest()
    assert man["kind"] == "climb_mocap" and man["clips"][0]["source"] == "mocap_ik" and not man["skipped"]


def test_no_climb_objects_is_an_error(fixture):
    _, _, rec = fixture
    with pytest.raises(ValueError, match="climb objects"):
        ClimbMocapReference([box_object((0.3, 0.3, 0.3))], clips=[rec])


def test_one_installed_climb_clip_if_present():
    """The installed mocap (holosoma demo data), first clip only: one kept climb-up onto the highest platform."""
    from padhoi.motion.record import MotionRecordError
    from padhoi.sim.climb_reference import load_climb_records
    from padhoi.sim.tasks import fallback_objects

    try:
        recs = load_climb_records(["mocap_climb_seq_0"])
    except (MotionRecordError, FileNotFoundError, OSError) as exc:
        pytest.skip(f"climb_demo mocap not installed: {exc}")
    ref = ClimbMocapReference(fallback_objects("climb"), clips=recs)
    man = ref.manifest()
    assert [r["clip"] for r in man["clips"]] == ["climb_demo/mocap_climb_seq_0#0"]
    row = man["clips"][0]
    assert 0.4 < row["step_height_m"] < 0.5 and row["ik_mean_error_m"] < 0.05
    assert row["max_object_penetration_m"] < 0.03 and row["top_standing_frames"] > 0
    assert [s["name"] for s in man["skipped"]] == [
        "climb_demo/mocap_climb_seq_0#1"
    ]  # the 21 s kneeling climb


def test_viz_motion_renders_an_ik_climb_segment_on_its_platform(tmp_path):
    from typer.testing import CliRunner

    from padhoi.viz.cli import app
    from padhoi.viz.mujoco_render import gl_backend

    if gl_backend() == "matplotlib":
        pytest.skip("no GL backend (EGL/OSMesa) on this machine")
    out = tmp_path / "climb.mp4"
    res = CliRunner().invoke(
        app, ["motion", "climb_ik:mocap_climb_seq_3#0", "--out", str(out), "--size", "64"]
    )
    assert res.exit_code == 0, res.output
    assert out.stat().st_size > 0 and (tmp_path / "climb_strip.png").exists() and "IK error" in res.output
    bad = CliRunner().invoke(app, ["motion", "climb_ik:mocap_climb_seq_3#9", "--out", str(out)])
    assert bad.exit_code != 0 and "mocap_climb_seq_3#0" in bad.output
