"""Coarse retargeter: shapes, loss, windows, lr schedule, resumable training, shape fit, IK, tiny end to end."""

import numpy as np
import pytest
import torch
from retarget_fixtures import synthetic_motion

from padhoi.geometry.rotations import matrix_to_rot6d
from padhoi.retarget.configuration_retarget import (
    BodyShapeConfig,
    CoarseModelConfig,
    IKConfig,
    RefineConfig,
    RetargeterTrainConfig,
)
from padhoi.retarget.modeling_retarget import (
    CoarseRetargeter,
    lr_at,
    predict_rotations,
    retarget_loss,
    sliding_windows,
    train_retargeter,
)
from padhoi.retarget.paired import Clip, build_pairs, heading_root, humanoid_playback, perturb, time_warp

TINY = dict(embed_dim=32, num_heads=4, ff_dim=64, num_layers=1)


def test_paper_defaults():
    c = RetargeterTrainConfig()
    m = c.model
    assert (m.window, m.input_dim, m.embed_dim, m.num_layers, m.num_heads, m.supervised_frames) == (
        40,
        270,
        256,
        3,
        8,
        3,
    )
    assert (c.w_root, c.w_pose, c.w_jpos, c.w_vel, c.lr, c.batch_size) == (0.02, 1.0, 1.0, 0.5, 1e-4, 256)
    assert lr_at(59_999, c) == 1e-4 and lr_at(60_000, c) == 5e-5 and lr_at(130_000, c) == 2.5e-5
    with pytest.raises(ValueError, match="num_heads"):
        CoarseModelConfig(embed_dim=30, num_heads=8)


def test_model_shapes_and_bad_input():
    model = CoarseRetargeter(CoarseModelConfig(**TINY))
    r6, p6 = model(torch.randn(2, 40, 270))
    assert r6.shape == (2, 3, 6) and p6.shape == (2, 3, 21, 6)
    with pytest.raises(ValueError, match=r"\(B, 40, 270\)"):
        model(torch.randn(2, 30, 270))


def test_sliding_windows_pad_and_end():
    f = torch.arange(5.0)[:, None].expand(5, 2)
    w = sliding_windows(f, 4)
    assert w.shape == (5, 4, 2)
    assert w[:, -1, 0].tolist() == [0, 1, 2, 3, 4]
    assert w[0, :, 0].tolist() == [0, 0, 0, 0] and w[4, :, 0].tolist() == [1, 2, 3, 4]


def test_loss_zero_at_target_and_weights(tiny_body):
    _, root, local = synthetic_motion(6)
    tr = torch.as_tensor(root, dtype=torch.float32).reshape(2, 3, 3, 3)
    tl = torch.as_tensor(local, dtype=torch.float32).reshape(2, 3, 21, 3, 3)
    cfg = RetargeterTrainConfig()
    b = torch.zeros(tiny_body.num_betas)
    exact = retarget_loss(matrix_to_rot6d(tr), matrix_to_rot6d(tl), tr, tl, tiny_body, b, cfg)
    assert exact["loss"].item() == pytest.approx(0.0, abs=1e-5)
    off = retarget_loss(matrix_to_rot6d(tr) + 0.1, matrix_to_rot6d(tl), tr, tl, tiny_body, b, cfg)
    assert off["root"].item() == pytest.approx(0.1, abs=1e-5)
    assert off["loss"].item() > 0.02 * 0.1  # root term + the FK terms it moves
    assert off["jpos"].item() > 0


def test_shape_fit_reduces_residuals(tiny_body):
    from padhoi.retarget.shape import fit_body_shape

    fit = fit_body_shape(tiny_body, BodyShapeConfig(iterations=150))
    assert fit.loss_final < fit.loss_initial
    assert fit.betas.shape == (tiny_body.num_betas,)
    assert np.allclose(fit.pelvis_offset, 0.0, atol=1e-6)  # humanoid pelvis = SMPL pelvis joint


def test_augmentations_keep_shapes():
    clip = Clip("c", 30.0, *synthetic_motion(40))
    p = perturb(clip, np.random.default_rng(0), 0.15, 5)
    assert p.local_rot.shape == clip.local_rot.shape
    ang = np.arccos(
        np.clip(
            (np.trace(np.swapaxes(clip.local_rot, -1, -2) @ p.local_rot, axis1=-2, axis2=-1) - 1) / 2, -1, 1
        )
    )
    assert 0 < ang.max() <= 0.15 + 1e-6
    w = time_warp(clip, 1.25)
    assert (
        w.frames == 32
        and np.allclose(w.pelvis[0], clip.pelvis[0])
        and np.allclose(w.pelvis[-1], clip.pelvis[-1])
    )


def test_train_resume_and_apply(tiny_body, tmp_path):
    from padhoi.retarget.apply import coarse_retarget
    from padhoi.retarget.ik import mapping_ik

    torch.manual_seed(0)
    betas = np.zeros(tiny_body.num_betas, np.float32)
    clips = [Clip(f"c{i}", 30.0, *synthetic_motion(60, i)) for i in range(2)]
    pairs = build_pairs(clips, tiny_body, betas)
    assert pairs.features[0].shape == (60, 270)
    assert np.allclose(pairs.root_rot[0], heading_root(clips[0].root_rot), atol=1e-6)
    cfg = RetargeterTrainConfig(
        model=CoarseModelConfig(**TINY), steps=30, batch_size=16, lr=1e-3, log_every=10, checkpoint_every=10
    )
    first = train_retargeter(pairs, tiny_body, betas, cfg, tmp_path)
    assert first.resumed_from == 0 and first.steps_done == 30
    assert first.loss_curve[-1]["loss"] < first.loss_curve[0]["loss"]
    second = train_retargeter(pairs, tiny_body, betas, cfg.model_copy(update={"steps": 40}), tmp_path)
    assert second.resumed_from == 30 and second.steps_done == 40 and len(second.loss_curve) == 4
    j, _, pos, quat = humanoid_playback(clips[0], tiny_body, betas)
    pose = coarse_retarget(second.model, tiny_body, betas, np.zeros(3), pos, quat, 30.0)
    assert pose.joints.shape == (60, 24, 3)
    assert np.allclose(pose.pelvis.numpy(), j[:, 0], atol=1e-5)  # root from the sim pelvis
    ik = mapping_ik(tiny_body, betas, np.zeros(3), pos, quat, IKConfig(iterations=150))
    mapped = [0, 6, 12, 17, 19, 21, 16, 18, 20, 2, 5, 8, 1, 4, 7]
    assert np.linalg.norm(ik.joints.numpy()[:, mapped] - j[:, mapped], axis=-1).mean() < 0.02
    r, lr = predict_rotations(second.model, pairs.features[0], batch_size=7)
    assert r.shape == (60, 3, 3) and lr.shape == (60, 21, 3, 3)


def test_refinement_removes_hand_penetration(tiny_body, box_sdf):
    from padhoi.retarget.body_utils import forward_at_pelvis
    from padhoi.retarget.refine import refine_motion

    t = 20
    pelvis = torch.tensor([[0.0, 0.0, 0.93]]).expand(t, 3)
    root = torch.eye(3).expand(t, 3, 3)
    local = torch.eye(3).expand(t, 21, 3, 3).clone()
    b = torch.zeros(tiny_body.num_betas)
    joints, _, _ = forward_at_pelvis(tiny_body, pelvis, root, local, b)
    # box top face 3 cm above the left palm: the hand is inside the box
    obj_t = (joints[:, 22] + torch.tensor([0.0, 0.0, -0.2 + 0.03])).clone()
    obj_r = torch.eye(3).expand(t, 3, 3)
    contacts = np.zeros((t, 2), bool)
    contacts[:, 0] = True
    res = refine_motion(
        tiny_body,
        pelvis,
        root,
        local,
        b,
        obj_t,
        obj_r,
        box_sdf,
        contacts,
        RefineConfig(iters_no_contact=40, iters_contact=60, lr=2e-2),
    )
    f = res.figures
    assert f["hand_pen_depth_mean_m_after"] < 0.5 * f["hand_pen_depth_mean_m_before"]
    assert f["energy_after"] < f["energy_before"]
    assert res.local_rot.shape == (t, 21, 3, 3)
    untouched = [j - 1 for j in range(1, 22) if j not in (13, 14, 16, 17, 18, 19, 20, 21)]
    assert torch.allclose(res.local_rot[:, untouched], local[:, untouched])


def test_quality_table_three_variants(tiny_body, box_sdf, tmp_path):
    from padhoi.retarget.configuration_retarget import RetargetEvalConfig
    from padhoi.retarget.evaluate import VARIANTS, EvalEpisode, evaluate_variants, write_table

    betas = np.zeros(tiny_body.num_betas, np.float32)
    clip = Clip("held", 30.0, *synthetic_motion(30, 3))
    joints, _, pos, quat = humanoid_playback(clip, tiny_body, betas)
    obj_t = joints[:, 22].astype(np.float64) + np.array([0.0, 0.0, -0.22])
    ep = EvalEpisode(
        "held", 30.0, pos, quat, obj_t, np.repeat(np.eye(3)[None], 30, 0), box_sdf, gt_joints=joints
    )
    model = CoarseRetargeter(CoarseModelConfig(**TINY))
    table, poses = evaluate_variants(
        [ep],
        tiny_body,
        betas,
        np.zeros(3),
        model,
        IKConfig(iterations=50),
        RefineConfig(iters_no_contact=5, iters_contact=10),
        RetargetEvalConfig(),
    )
    assert list(table) == list(VARIANTS)
    for row in table.values():
        assert 0 <= row["C_F1"] <= 1 and row["P_hand"] >= 0 and row["MPJPE"] >= 0
    assert table["Mapping+IK"]["MPJPE"] < table["Coarse"]["MPJPE"]  # untrained network vs IK
    md, js = write_table(table, tmp_path)
    assert "Coarse+Refine" in md.read_text()


def test_side_by_side_video(tiny_body, box_sdf, tmp_path):
    from padhoi.retarget.evaluate import VARIANTS, EvalEpisode, write_side_by_side_video
    from padhoi.retarget.ik import PoseSolution

    betas = np.zeros(tiny_body.num_betas, np.float32)
    clip = Clip("v", 30.0, *synthetic_motion(4, 1))
    joints, grot, pos, quat = humanoid_playback(clip, tiny_body, betas)
    pose = PoseSolution(
        torch.as_tensor(clip.pelvis),
        torch.as_tensor(clip.root_rot),
        torch.as_tensor(clip.local_rot),
        torch.as_tensor(joints),
    )
    ep = EvalEpisode(
        "v", 30.0, pos, quat, np.zeros((4, 3)), np.repeat(np.eye(3)[None], 4, 0), box_sdf, gt_joints=joints
    )
    path = write_side_by_side_video({v: pose for v in VARIANTS}, ep, tmp_path / "v.mp4", 3, np.full(3, 0.2))
    assert path.exists() and path.stat().st_size > 0
