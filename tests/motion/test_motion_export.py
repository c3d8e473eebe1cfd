"""``padhoi export``: the AMASS-style npz reads back through padhoi's own AMASS loader to the same motion, a
standing body is Z-up in SMPL's axes, and the csv reads back to the same joints, object and contacts."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from padhoi.geometry import rotations as rot
from padhoi.motion.export import csv_columns, export_record, to_amass_arrays
from padhoi.motion.record import MotionRecord, MotionRecordError, write_records
from padhoi.motion.smpl_param_loaders import load_amass_npz

T = 20


def _record(seed: int = 0, name: str = "clip") -> MotionRecord:
    rng = np.random.default_rng(seed)
    quats = rng.normal(size=(T, 22, 4))
    quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
    return MotionRecord(
        name=name,
        fps=30.0,
        skeleton="smpl22",
        root_trans=rng.normal(0, 1, (T, 3)) + [0, 0, 0.9],
        root_rot=quats[:, 0],
        local_rot=quats[:, 1:],
        joints=rng.normal(0, 1, (T, 24, 3)),
        obj_id="box",
        obj_trans=rng.normal(0, 1, (T, 3)),
        obj_rot=quats[:, 5],
        contacts=rng.random((T, 2)) > 0.5,
        task="carry",
    )


def test_npz_reads_back_through_the_amass_loader_to_the_same_motion(tmp_path):
    rec = _record()
    path = export_record(rec, "npz", tmp_path / "clip.npz")
    back = load_amass_npz(path)
    np.testing.assert_allclose(back.root_trans, rec.root_trans, atol=1e-6)
    for a, b in ((back.root_rot, rec.root_rot), (back.local_rot, rec.local_rot)):
        np.testing.assert_allclose(rot.quat_to_matrix(a), rot.quat_to_matrix(b), atol=1e-5)
    assert back.fps == 30.0
    z = np.load(path)
    assert z["poses"].shape == (T, 66) and str(z["padhoi_body_model"]) == "anny"


def test_a_standing_body_is_z_up_in_smpl_axes():
    rec = _record()
    rec = rec.replace(
        root_rot=np.tile([1.0, 0, 0, 0], (T, 1)).astype(np.float32)
    )  # canonical: standing, facing +x
    root = rot.axis_angle_to_matrix(to_amass_arrays(rec)["poses"][:, :3])
    np.testing.assert_allclose(
        root @ [0.0, 1.0, 0.0], np.tile([0.0, 0.0, 1.0], (T, 1)), atol=1e-6
    )  # SMPL up: +Z
    np.testing.assert_allclose(
        root @ [0.0, 0.0, 1.0], np.tile([1.0, 0.0, 0.0], (T, 1)), atol=1e-6
    )  # faces +X


def test_csv_reads_back_to_the_same_values(tmp_path):
    rec = _record()
    path = export_record(rec, "csv", tmp_path / "clip.csv")
    table = np.genfromtxt(path, delimiter=",", names=True)
    cols, _ = csv_columns(rec)
    assert list(table.dtype.names) == cols and len(table) == T
    np.testing.assert_allclose(table["j22_l_hand_z"], rec.joints[:, 22, 2], atol=1e-6)
    np.testing.assert_allclose(table["obj_qw"], rec.obj_rot[:, 0], atol=1e-6)
    assert np.array_equal(table["contact_right"].astype(bool), rec.contacts[:, 1])
    np.testing.assert_allclose(table["time_s"], np.arange(T) / 30.0, atol=1e-6)


def test_joints_only_records_are_refused_for_npz_with_a_way_out(tmp_path):
    rec = MotionRecord(
        name="mocap", fps=30.0, skeleton="smpl22", root_trans=np.zeros((T, 3)), joints=np.zeros((T, 24, 3))
    )
    with pytest.raises(MotionRecordError, match="export joints-only records as csv"):
        export_record(rec, "npz", tmp_path / "x.npz")
    assert export_record(rec, "csv", tmp_path / "x.csv").exists()


def test_cli_exports_a_records_folder(tmp_path):
    from flows.cli import app

    write_records(tmp_path / "art" / "records", [_record(0, "a/one"), _record(1, "a/two")])
    runner = CliRunner()
    res = runner.invoke(
        app, ["export", str(tmp_path / "art"), "--format", "csv", "--out", str(tmp_path / "out")]
    )
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a__one.csv", "a__two.csv"]
    res = runner.invoke(app, ["export", str(tmp_path / "art"), "-i", "1", "--out", str(tmp_path / "npz")])
    assert res.exit_code == 0 and [p.name for p in (tmp_path / "npz").iterdir()] == ["a__two.npz"]
    bad = runner.invoke(app, ["export", str(tmp_path / "art"), "--format", "fbx"])
    assert bad.exit_code == 2 and "use one of npz, bvh, glb, humanml3d, csv" in bad.output


def _rigid_record() -> MotionRecord:
    """A record whose joints are the FK of its rotations through fixed bones (what a body model gives)."""
    from padhoi.body.constants import SMPL_PARENTS
    from padhoi.dataset.features import global_rotations

    rec = _record(3)
    rng = np.random.default_rng(4)
    bones = rng.normal(0, 0.12, (24, 3))
    glob = global_rotations(
        rot.quat_to_matrix(rec.root_rot.astype(np.float64)),
        rot.quat_to_matrix(rec.local_rot.astype(np.float64)),
    )
    joints = np.zeros((T, 24, 3))
    joints[:, 0] = rec.root_trans
    for j in range(1, 24):
        joints[:, j] = joints[:, SMPL_PARENTS[j]] + glob[:, SMPL_PARENTS[j]] @ bones[j]
    return rec.replace(joints=joints.astype(np.float32))


def test_bvh_reads_back_in_bvhio_to_the_same_joints(tmp_path):
    bvhio = pytest.importorskip("bvhio")
    from padhoi.body.constants import SMPL_JOINT_NAMES
    from padhoi.motion.export import BVH_FROM_WORLD, BVH_UNITS

    rec = _rigid_record()
    path = export_record(rec, "bvh", tmp_path / "clip.bvh")
    root = bvhio.readAsHierarchy(str(path))
    joints = {j.Name: j for j, _, _ in root.layout()}
    assert len(joints) == 22 and root.Name == "pelvis"
    worst = 0.0
    for f in range(T):
        root.loadPose(f)
        for k in range(22):
            world = BVH_FROM_WORLD.T @ np.array(joints[SMPL_JOINT_NAMES[k]].PositionWorld) / BVH_UNITS
            worst = max(worst, float(np.linalg.norm(world - rec.joints[f, k])))
    assert worst < 1e-3  # the file's forward kinematics gives the record's joints to 1 mm
    assert "Frame Time: 0.03333333" in path.read_text()


def test_humanml3d_features_invert_to_the_processed_joints_and_mark_planted_feet(tmp_path):
    from padhoi.motion.humanml3d import FEATURE_DIM, humanml3d_features, process_joints, recover_joints

    rec = _rigid_record()
    rng = np.random.default_rng(5)
    walk = rec.joints.astype(np.float64).copy()
    walk += np.cumsum(rng.normal(0, 0.02, (T, 1, 3)) * [1, 1, 0], 0)  # the whole body drifts over the floor
    feats = humanml3d_features(walk)
    assert feats.shape == (T - 1, FEATURE_DIM) and np.isfinite(feats).all()
    np.testing.assert_allclose(recover_joints(feats), process_joints(walk)[:-1], atol=1e-9)
    processed = process_joints(walk)
    assert abs(processed[..., 1].min()) < 1e-12 and np.allclose(processed[0, 0, [0, 2]], 0)  # floor, origin
    still = np.repeat(walk[:1], T, 0)
    assert humanml3d_features(still)[:, -4:].all()  # a body that does not move has its feet planted
    path = export_record(rec, "humanml3d", tmp_path / "clip.npy")
    assert np.load(path).shape == (len(rec.resample(20.0).joints) - 1, FEATURE_DIM)


def test_glb_reads_back_in_pygltflib_to_the_same_joints(tmp_path):
    pygltflib = pytest.importorskip("pygltflib")
    from padhoi.body.constants import SMPL_PARENTS
    from padhoi.motion.export import BVH_FROM_WORLD

    rec = _rigid_record()
    path = export_record(rec, "glb", tmp_path / "clip.glb")
    gltf = pygltflib.GLTF2().load(str(path))
    blob = gltf.binary_blob()

    def accessor(i: int) -> np.ndarray:
        acc, view = gltf.accessors[i], gltf.bufferViews[gltf.accessors[i].bufferView]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc.type]
        raw = np.frombuffer(blob[view.byteOffset : view.byteOffset + view.byteLength], np.float32)
        return raw.reshape(acc.count, width)

    anim = gltf.animations[0]
    times = accessor(anim.samplers[0].input)[:, 0]
    np.testing.assert_allclose(times, np.arange(T) / 30.0, atol=1e-6)
    track = {(c.target.node, c.target.path): accessor(anim.samplers[c.sampler].output) for c in anim.channels}
    assert len(gltf.nodes) == 24 and len(anim.channels) == 23
    worst = 0.0
    for f in range(T):
        world_rot, world_pos = {}, {}
        for j in range(24):
            rest = np.asarray(gltf.nodes[j].translation, np.float64)
            local_t = track[(0, "translation")][f] if j == 0 else rest
            q = track[(j, "rotation")][f] if (j, "rotation") in track else np.array([0, 0, 0, 1.0])
            local_r = rot.quat_to_matrix(np.array([q[3], q[0], q[1], q[2]], np.float64))
            if j == 0:
                world_rot[j], world_pos[j] = local_r, local_t
            else:
                p = SMPL_PARENTS[j]
                world_pos[j] = world_pos[p] + world_rot[p] @ local_t
                world_rot[j] = world_rot[p] @ local_r
        for j in range(24):
            worst = max(worst, float(np.linalg.norm(BVH_FROM_WORLD.T @ world_pos[j] - rec.joints[f, j])))
    assert worst < 1e-3  # the node hierarchy and its animation give the record's 24 joints to 1 mm
