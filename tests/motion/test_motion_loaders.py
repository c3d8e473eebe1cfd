"""Loaders on fixtures built to the documented formats and on the installed clips; the motions stage."""

from __future__ import annotations

import json

import joblib
import numpy as np
import pytest

from padhoi.body.constants import HUMANOID_BODY_INDEX, SMPL_PARENTS
from padhoi.geometry import rotations as rot
from padhoi.motion.configuration_motion import MotionsConfig, MotionSourceConfig
from padhoi.motion.deepmimic_loader import load_deepmimic_file
from padhoi.motion.loaders import list_clips, load_source
from padhoi.motion.record import MotionRecordError
from padhoi.motion.smpl_param_loaders import load_amass_npz, load_omomo_joblib


def test_deepmimic_fixture_varying_dt(deepmimic_fixture):
    rec = load_deepmimic_file(deepmimic_fixture)
    assert rec.fps == 30.0 and rec.num_frames == 5  # 0.15 s at 30 fps
    # DeepMimic (x, y, z) Y-up -> (x, -z, y): pelvis at height 0.85, x follows the piecewise-linear path
    assert np.allclose(rec.root_trans[:, 2], 0.85, atol=1e-6)
    t = np.arange(5) / 30.0
    expected_x = np.where(t < 0.05, t, 0.05 + 2.0 * (t - 0.05))
    assert np.allclose(rec.root_trans[:, 0], expected_x, atol=1e-6)
    assert np.allclose(rec.root_trans[:, 1], 0.0, atol=1e-6)
    bad = deepmimic_fixture.with_name("bad.txt")
    bad.write_text(json.dumps({"Frames": [[0.1] * 43, [0.0] * 43]}))
    with pytest.raises(MotionRecordError, match="44"):
        load_deepmimic_file(bad)


def test_deepmimic_installed_clips():
    src = MotionSourceConfig(name="dm", kind="deepmimic")
    assert len(list_clips(src)) == 15
    walk = load_source(src.model_copy(update={"clips": ("walk",)}))[0]
    assert walk.name == "dm/walk" and walk.fps == 30.0 and walk.skeleton == "humanoid15"
    assert 0.75 < walk.root_trans[:, 2].mean() < 0.95  # pelvis height, Z-up
    assert walk.root_trans[-1, 0] - walk.root_trans[0, 0] > 0.8  # walks forward along +X
    j = walk.joints
    head, rfoot, lfoot = (HUMANOID_BODY_INDEX[n] for n in ("head", "right_foot", "left_foot"))
    assert (j[:, head, 2] > j[:, 0, 2] + 0.3).all() and (j[:, rfoot, 2] < 0.2).mean() > 0.5
    assert (j[:, 9, 1] < j[:, 12, 1]).all()  # right thigh at -Y of the left (facing +X)
    # knees bend forward: the shin's local rotation is about +Y with positive angle
    shin = rot.quat_to_axis_angle(walk.local_rot[:, HUMANOID_BODY_INDEX["right_shin"] - 1].astype(np.float64))
    assert (shin[:, 1] > -1e-3).all() and np.allclose(shin[:, [0, 2]], 0, atol=1e-5)
    # elbows bend forward: the hand sits in front (+X, heading frame) of the elbow on average
    hq = rot.yaw_matrix(-rot.heading_angle(walk.root_rot.astype(np.float64)))
    fwd = np.einsum("tij,tj->ti", hq, j[:, 5] - j[:, 4])[:, 0]
    assert fwd.mean() > 0


def test_omomo_demo_clips_are_rigid_and_labelled():
    recs = load_source(MotionSourceConfig(name="od", kind="omomo_demo"))
    assert sorted(r.num_frames for r in recs) == [196, 222]
    for r in recs:
        assert r.obj_id == "omomo_largebox" and r.contacts.any(0).all() and r.task == "carry"
        # local rotations + joint positions are consistent: bone offsets in the parent frame are constant
        g = [r.root_rot.astype(np.float64)]
        for jj in range(1, 22):
            g.append(rot.quat_mul(g[SMPL_PARENTS[jj]], r.local_rot[:, jj - 1].astype(np.float64)))
        for jj in (4, 7, 18, 20):  # knee, ankle, elbow, wrist
            p = SMPL_PARENTS[jj]
            off = rot.quat_rotate(
                rot.quat_conjugate(g[p]), (r.joints[:, jj] - r.joints[:, p]).astype(np.float64)
            )
            assert off.std(0).max() < 0.01, (r.name, jj)
        # hands at the box when in contact
        d = np.linalg.norm(r.joints[:, 22] - r.obj_trans, axis=-1)
        assert d[r.contacts[:, 0]].mean() < 0.45 < d[~r.contacts[:, 0]].mean()


def test_climb_clips_joints_only():
    recs = load_source(MotionSourceConfig(name="cl", kind="climb_demo", max_frames=100))
    assert len(recs) == 5 and all(not r.has_rotations and r.joints.shape == (100, 24, 3) for r in recs)
    assert all(r.joints[:, 15, 2].mean() > r.joints[:, 0, 2].mean() for r in recs)  # head above pelvis


def _omomo_seq(name="sub16_clothesstand_000", t=6):
    rng = np.random.default_rng(0)
    return {
        "seq_name": name,
        "betas": rng.normal(size=(1, 16)),
        "gender": "male",
        "trans": rng.normal(size=(t, 3)),
        "root_orient": rng.normal(size=(t, 3)) * 0.3,
        "pose_body": rng.normal(size=(t, 63)) * 0.2,
        "rest_offsets": rng.normal(size=(24, 3)),
        "trans2joint": np.array([0.0, 0.2, -0.03]),
        "obj_trans": rng.normal(size=(t, 3, 1)),
        "obj_rot": rot.axis_angle_to_matrix(rng.normal(size=(t, 3))),
        "obj_scale": np.ones(t),
        "obj_com_pos": rng.normal(size=(t, 3)),
    }


def test_omomo_joblib_fixture(tmp_path):
    from padhoi.body.smplx_backend import NATIVE_FROM_CANONICAL as A

    p = tmp_path / "test_diffusion_manip_seq_joints24.p"
    seqs = {0: _omomo_seq(), 1: _omomo_seq("sub17_largebox_001")}
    joblib.dump(seqs, p)
    recs = load_omomo_joblib(p)
    assert [r.name for r in recs] == ["sub16_clothesstand_000", "sub17_largebox_001"]
    r, s = recs[0], seqs[0]
    assert r.obj_id == "omomo_clothesstand" and r.betas.shape == (16,)
    assert np.allclose(r.root_trans, s["trans"] - s["trans2joint"], atol=1e-6)
    native = rot.quat_to_matrix(r.root_rot.astype(np.float64)) @ A.T
    assert np.allclose(native, rot.axis_angle_to_matrix(s["root_orient"]), atol=1e-5)
    bad = dict(seqs[0])
    del bad["pose_body"]
    joblib.dump({0: bad}, p)
    with pytest.raises(MotionRecordError, match="pose_body"):
        load_omomo_joblib(p)


def test_amass_fixture(tmp_path):
    from padhoi.motion.smpl_param_loaders import SMPLH_MEAN_PELVIS

    t = 12
    rng = np.random.default_rng(1)
    p = tmp_path / "clip_poses.npz"
    np.savez(
        p,
        poses=rng.normal(size=(t, 156)) * 0.2,
        trans=rng.normal(size=(t, 3)),
        betas=rng.normal(size=16),
        mocap_framerate=np.array(120.0),
        gender="female",
    )
    rec = load_amass_npz(p)
    assert rec.fps == 120.0 and rec.local_rot.shape == (t, 21, 4) and rec.meta["pelvis_offset"] == "mean"
    assert np.allclose(rec.root_trans, np.load(p)["trans"] + SMPLH_MEAN_PELVIS, atol=1e-6)
    r30 = load_source(MotionSourceConfig(name="am", kind="amass", path=str(tmp_path)))[0]
    assert r30.fps == 30.0 and r30.num_frames == 3
    np.savez(tmp_path / "broken.npz", trans=np.zeros((3, 3)))
    with pytest.raises(MotionRecordError, match="poses"):
        load_amass_npz(tmp_path / "broken.npz")


def test_source_config_errors():
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="path is required"):
        MotionSourceConfig(name="o", kind="omomo")
    with pytest.raises(ValidationError, match="duplicate"):
        MotionsConfig(
            sources=(
                MotionSourceConfig(name="a", kind="deepmimic"),
                MotionSourceConfig(name="a", kind="deepmimic"),
            )
        )
    with pytest.raises(MotionRecordError, match="unknown clips"):
        load_source(MotionSourceConfig(name="dm", kind="deepmimic", clips=("moonwalk",)))


def test_motions_stage_writes_records_and_index(tmp_path, deepmimic_fixture):
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.motion.record import read_records
    from padhoi.motion.stage import MOTIONS_STAGE
    from padhoi.stage import StageContext

    cfg = MotionsConfig(
        sources=(
            MotionSourceConfig(name="dm", kind="deepmimic", clips=("walk", "run")),
            MotionSourceConfig(name="od", kind="omomo_demo", clips=("sub3_largebox_003",), max_frames=60),
        )
    )
    out = tmp_path / "out"
    out.mkdir()
    figs = MOTIONS_STAGE.run(StageContext(config=cfg, inputs={}, out_dir=out, shared={"body": BodyConfig()}))
    assert (
        figs["num_records"] == 3
        and figs["records_per_source"] == {"dm": 2, "od": 1}
        and figs["num_with_object"] == 1
    )
    index = json.loads((out / "index.json").read_text())
    recs = read_records(out / "records")
    assert (
        [r.name for r in recs]
        == [row["name"] for row in index]
        == ["dm/walk", "dm/run", "od/sub3_largebox_003"]
    )
    assert recs[2].num_frames == 60 and json.dumps(figs)


def test_a_missing_omomo_file_names_the_field_and_what_to_download(tmp_path):
    from padhoi.motion.configuration_motion import MotionSourceConfig
    from padhoi.motion.loaders import load_source
    from padhoi.motion.record import MotionRecordError

    src = MotionSourceConfig(name="omomo_test", kind="omomo", path=str(tmp_path / "test.p"), split="test")
    with pytest.raises(
        MotionRecordError, match=r"motions.sources\[omomo_test\].path .* is not a file.*train_diffusion"
    ):
        load_source(src)
