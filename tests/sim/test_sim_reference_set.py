"""Reference sets: Euler branch inside the joint limits, playback checks per clip, posture statistics."""

import json

import numpy as np
from scipy.spatial.transform import Rotation

from padhoi.metrics.posture import foot_skate, joint_angles, posture_summary
from padhoi.sim.authored import AuthoredReference
from padhoi.sim.reference import ball_hinge_angles
from padhoi.sim.reference_set import PLAYBACK_LIMITS, reference_set_manifest
from padhoi.sim.tasks import fallback_objects


def test_ball_hinge_angles_keep_the_rotation_and_pick_the_branch_inside_the_limits():
    q = Rotation.random(300, random_state=1).as_quat()[:, [3, 0, 1, 2]]
    ranges = np.radians([[-180.0, 60.0], [-45.0, 180.0], [-90.0, 90.0]])  # left shoulder (y, x, z)
    e = ball_hinge_angles(q, ranges)
    back = Rotation.from_euler("YXZ", e).as_quat()[:, [3, 0, 1, 2]]
    assert np.abs(np.abs((back * q).sum(1)) - 1).max() < 1e-9
    plain = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler("YXZ")

    def excess(a):
        return np.maximum(np.maximum(ranges[:, 0] - a, a - ranges[:, 1]), 0).sum(1)

    assert (excess(e) <= excess(plain) + 1e-12).all() and (excess(e) < excess(plain) - 0.1).sum() > 10


def test_reference_set_manifest_checks_every_clip():
    chairs = fallback_objects("sit")[:2]
    man = reference_set_manifest(("walk", "authored:sit_down"), ("authored:sit_down",), chairs, "sit")
    rows = {r["clip"]: r for r in man["clips"]}
    assert set(man["sources"]) == {"deepmimic", "authored"} and len(rows) == 3
    walk = rows["deepmimic/walk"]
    assert walk["passed"] and walk["max_floor_penetration_m"] < PLAYBACK_LIMITS["max_floor_penetration_m"]
    assert 150 < walk["posture"]["hip_deg"] <= 180 and walk["posture"]["torso_tilt_deg"] < 15
    sit = [r for r in man["clips"] if r["source"] == "authored"]
    assert all(r["passed"] and r["use"] == "amp rsi" for r in sit)
    seat = man["seated_reference"]
    assert 80 < seat["hip_deg"] < 115 and 80 < seat["knee_deg"] < 115 and seat["torso_tilt_deg"] < 15
    assert 0.0 < seat["pelvis_above_m"] < 0.2 and seat["foot_skate_m_s"] < 1e-6
    assert man["passed"] == 3 and man["failed_clips"] == [] and man["authored_note"]
    json.dumps(man)  # JSON-serialisable


def test_posture_of_standing_and_seated_frames():
    ref = AuthoredReference(fallback_objects("sit")[:1], clips=("sit_down",))
    pb = ref.motion.clips[0]
    ang = joint_angles(pb.body_pos, pb.body_quat)
    assert ang["hip_deg"][0] > 165 and ang["knee_deg"][0] > 160  # standing: (nearly) straight hips and knees
    seated = posture_summary(
        pb.body_pos, pb.body_quat, pb.fps, np.arange(ref.authored[0].seated_from, len(pb.qpos))
    )
    assert 80 < seated["hip_deg"] < 115 and seated["frames"] == len(pb.qpos) - ref.authored[0].seated_from
    slide = pb.body_pos.copy()
    slide[:, :, 0] += (
        np.arange(len(slide))[:, None] * 0.01
    )  # every body slides 1 cm per frame: 0.3 m/s at 30 fps
    assert abs(foot_skate(slide, 30.0) - 0.3) < 1e-6 and foot_skate(pb.body_pos, 30.0) < 1e-9
