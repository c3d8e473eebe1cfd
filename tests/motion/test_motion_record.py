"""MotionRecord validation, time/space operations and I/O."""

from __future__ import annotations

import numpy as np
import pytest
from motion_fixtures import make_record

from padhoi.geometry import rotations as rot
from padhoi.motion.record import MotionRecord, MotionRecordError, read_records, write_records


def test_validation_errors_name_the_field():
    with pytest.raises(MotionRecordError, match="local_rot has shape"):
        MotionRecord(
            name="x",
            fps=30,
            skeleton="smpl22",
            root_trans=np.zeros((5, 3)),
            root_rot=np.tile([1.0, 0, 0, 0], (5, 1)),
            local_rot=np.tile([1.0, 0, 0, 0], (5, 14, 1)),
        )
    with pytest.raises(MotionRecordError, match="rotations .* or joints"):
        MotionRecord(name="x", fps=30, skeleton="smpl22", root_trans=np.zeros((5, 3)))
    with pytest.raises(MotionRecordError, match="fps"):
        MotionRecord(
            name="x", fps=-1, skeleton="smpl22", root_trans=np.zeros((5, 3)), joints=np.zeros((5, 24, 3))
        )
    with pytest.raises(MotionRecordError, match="non-unit"):
        MotionRecord(
            name="x",
            fps=30,
            skeleton="smpl22",
            root_trans=np.zeros((2, 3)),
            root_rot=np.ones((2, 4)),
            local_rot=np.tile([1.0, 0, 0, 0], (2, 21, 1)),
        )
    rec = MotionRecord(
        name="j", fps=30, skeleton="smpl22", root_trans=np.zeros((4, 3)), joints=np.zeros((4, 24, 3))
    )
    assert not rec.has_rotations and rec.joints.dtype == np.float32


def test_resample_slerp_and_duration(record):
    r = record.resample(15.0)
    assert r.num_frames == 10 and r.fps == 15.0
    assert np.allclose(r.root_trans[1], record.root_trans[2], atol=1e-6)
    up = record.resample(60.0)
    assert up.num_frames == 39
    mid = rot.slerp(
        record.local_rot[0].astype(np.float64), record.local_rot[1].astype(np.float64), np.full(21, 0.5)
    )
    assert np.allclose(np.abs((up.local_rot[1] * mid).sum(-1)), 1.0, atol=1e-5)
    assert np.allclose(up.root_trans[1], 0.5 * (record.root_trans[0] + record.root_trans[1]), atol=1e-6)
    assert up.contacts.dtype == bool


def test_trim_windows(record):
    w = record.windows(8, 5)
    assert [x.num_frames for x in w] == [8, 8, 8] and w[1].name == "clip@5"
    assert np.allclose(w[2].root_trans, record.root_trans[10:18]) and w[2].meta["frame_offset"] == 10
    assert record.windows(30, 1) == []
    with pytest.raises(MotionRecordError, match="no frames"):
        record.trim(25, 30)


def test_mirror_is_an_involution_and_swaps_sides(record):
    m = record.mirror()
    assert np.allclose(m.joints[:, 1, 1], -record.joints[:, 2, 1])  # mirrored l_hip = reflected r_hip
    assert np.array_equal(m.contacts, record.contacts[:, ::-1])
    mm = m.mirror()
    assert np.allclose(mm.joints, record.joints, atol=1e-6) and np.allclose(
        mm.local_rot, record.local_rot, atol=1e-6
    )
    # reflected rotations are proper rotations equal to M R M
    mat = rot.quat_to_matrix(record.root_rot.astype(np.float64))
    mref = np.diag([1.0, -1, 1])
    assert np.allclose(rot.quat_to_matrix(m.root_rot.astype(np.float64)), mref @ mat @ mref, atol=1e-6)


def test_to_z_up(record):
    y_up = record.replace(root_trans=np.tile([1.0, 2.0, 3.0], (20, 1)))
    z = y_up.to_z_up("y")
    assert np.allclose(z.root_trans[0], [1.0, -3.0, 2.0])
    assert z.to_z_up("z") is z
    with pytest.raises(MotionRecordError, match="up_axis"):
        record.to_z_up("x")


def test_write_read_round_trip(tmp_path, record):
    recs = [record, make_record(t=5, name="other/clip", with_obj=False)]
    paths = write_records(tmp_path / "recs", recs)
    assert all(p.parent == tmp_path / "recs" for p in paths)
    assert not list((tmp_path / "recs").glob(".tmp_*"))
    back = read_records(tmp_path / "recs")
    assert [r.name for r in back] == ["clip", "other/clip"]
    assert (
        np.array_equal(back[0].local_rot, record.local_rot)
        and back[0].obj_id == "box"
        and back[1].obj_trans is None
    )
    (tmp_path / "recs" / "99999_bad.npz").write_bytes(b"not a zip")
    with pytest.raises(MotionRecordError, match="99999_bad"):
        read_records(tmp_path / "recs")
