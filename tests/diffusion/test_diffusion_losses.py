"""CHOIS's auxiliary losses: zero on the truth, the right size for a known error, and wired into training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from padhoi.body.constants import SMPL_PARENTS
from padhoi.body.kinematic import bone_offsets, forward_kinematics, local_from_global
from padhoi.dataset.features import sequence_to_features
from padhoi.diffusion.losses import (
    FK_JOINTS,
    DenoiserLoss,
    LossWeights,
    fk_loss,
    object_points_loss,
)
from padhoi.geometry.rotations import matrix_to_rot6d, quat_to_matrix

T = 12


def _rigid_motion(seed: int = 0) -> torch.Tensor:
    """(1, T, 220) raw features of a rigid 24-joint skeleton: random bone offsets, random global rotations, joints
    by FK (joints 22/23 hang off the wrists' rotations), a box moving along x, random contacts."""
    rng = np.random.default_rng(seed)
    offsets = rng.normal(0, 0.15, (24, 3))
    quats = rng.normal(size=(T, 22, 4))
    rots = quat_to_matrix(quats / np.linalg.norm(quats, axis=-1, keepdims=True))
    joints = np.zeros((T, 24, 3))
    joints[:, 0] = rng.normal(0, 0.5, (T, 3))
    for j in range(1, 24):
        p = SMPL_PARENTS[j]
        joints[:, j] = joints[:, p] + rots[:, p] @ offsets[j]
    obj_t = np.stack([np.linspace(0, 1, T), np.zeros(T), np.full(T, 0.2)], -1)
    obj_r = np.tile(np.eye(3), (T, 1, 1))
    contacts = rng.integers(0, 2, (T, 4)).astype(float)
    feats = sequence_to_features(joints, matrix_to_rot6d(rots), obj_t, obj_r, contacts)
    return torch.as_tensor(feats, dtype=torch.float32)[None]


def test_fk_reproduces_a_rigid_skeleton_and_sees_a_wrong_wrist():
    raw = _rigid_motion()
    valid = torch.ones(1, T)
    joints = raw[..., 12:84].reshape(1, T, 24, 3)
    from padhoi.diffusion.losses import _joints_and_rotations

    _, rots = _joints_and_rotations(raw)
    rest = bone_offsets(joints, rots, valid)[:, None]
    fk, _ = forward_kinematics(rest, joints[:, :, 0], rots[:, :, 0], local_from_global(rots))
    assert torch.allclose(fk, joints, atol=1e-5)  # offsets read off the window reproduce it
    assert float(fk_loss(raw, raw, valid)) < 1e-5
    bent = raw.clone()  # the left wrist (joint 20) rotated by 90° about z: its hand joint 22 moves
    d6 = bent[..., 84 + 6 * 20 : 84 + 6 * 21].reshape(1, T, 6)
    bent[..., 84 + 6 * 20 : 84 + 6 * 21] = torch.stack(
        [-d6[..., 1], d6[..., 0], d6[..., 2], -d6[..., 4], d6[..., 3], d6[..., 5]], -1
    )
    assert float(fk_loss(bent, raw, valid)) > 1e-3
    assert 22 in FK_JOINTS and 0 not in FK_JOINTS


def test_object_points_loss_measures_the_pose_error_in_metres():
    raw = _rigid_motion()
    valid = torch.ones(1, T)
    points = torch.randn(1, 1024, 3) * 0.2
    assert float(object_points_loss(raw, raw, points, valid, 100)) == pytest.approx(0.0, abs=1e-7)
    moved = raw.clone()
    moved[..., 0] += 0.1  # object 10 cm off along x: mean |error| over xyz = 0.1 / 3
    assert float(object_points_loss(moved, raw, points, valid, 100)) == pytest.approx(0.1 / 3, rel=1e-4)
    half = torch.cat([torch.ones(1, T // 2), torch.zeros(1, T - T // 2)], 1)
    late = raw.clone()
    late[:, T // 2 :, 0] += 5.0  # only invalid (padded) frames are wrong: they do not count
    assert float(object_points_loss(late, raw, points, half, 100)) == pytest.approx(0.0, abs=1e-6)


def test_the_total_adds_each_weighted_term_and_reports_it():
    raw = _rigid_motion()
    mean, std = raw[0].mean(0).numpy(), raw[0].std(0).numpy() + 0.1
    x0 = (raw - torch.as_tensor(mean)) / torch.as_tensor(std)

    class Oracle(torch.nn.Module):  # predicts x0 exactly, plus a known shift on the object x channel
        def __init__(self, shift: float) -> None:
            super().__init__()
            self.shift = shift

        def forward(self, x_t, t, known, mask, bps, text, lengths):
            out = x0.clone()
            out[..., 0] += self.shift / float(std[0])
            return out

    from padhoi.diffusion.configuration_diffusion import ScheduleConfig
    from padhoi.diffusion.schedule import CosineSchedule

    sched = CosineSchedule(ScheduleConfig(num_steps=10))
    basis = np.random.default_rng(1).normal(0, 0.2, (64, 3)).astype(np.float32)
    args = (
        sched,
        x0,
        torch.zeros_like(x0, dtype=torch.bool),
        torch.zeros(1, 64, 3),
        torch.zeros(1, 8),
        torch.tensor([T]),
    )
    loss = DenoiserLoss(mean, std, basis)
    total, terms = loss(Oracle(0.0), *args)
    assert set(terms) == {"diff", "contact", "fk", "obj"} and float(total) < 1e-4
    total, terms = loss(Oracle(0.3), *args)
    assert terms["obj"] == pytest.approx(0.1, rel=1e-3) and terms["fk"] < 1e-4 and terms["contact"] < 1e-5
    assert float(total) == pytest.approx(
        terms["diff"] + 0.5 * terms["fk"] + terms["contact"] + terms["obj"], rel=1e-5
    )
    off = DenoiserLoss(mean, std, basis, LossWeights(contact=0.0, fk=0.0, obj=0.0))
    assert set(off(Oracle(0.3), *args)[1]) == {"diff"}  # L1 on x0 only, as before
    assert "obj" not in DenoiserLoss(mean, std, None)(Oracle(0.3), *args)[1]  # no basis: no object points


def test_training_logs_every_term_and_uses_the_datasets_basis(tmp_path, hash_text):
    import json

    from diffusion_fixtures import SyntheticWindows, tiny_config

    from padhoi.diffusion.train import train_diffusion

    data = SyntheticWindows(n=8)
    train_diffusion(tiny_config(steps=4, log_every=2), data, tmp_path / "plain", hash_text)
    log = json.loads((tmp_path / "plain" / "losses.json").read_text())
    assert not log["bps_basis"] and {"diff", "fk"} <= set(log["terms"][-1]) and "obj" not in log["terms"][-1]
    data.bps_basis = np.random.default_rng(0).normal(0, 0.3, (16, 3)).astype(np.float32)
    train_diffusion(tiny_config(steps=4, log_every=2), data, tmp_path / "basis", hash_text)
    log = json.loads((tmp_path / "basis" / "losses.json").read_text())
    assert log["bps_basis"] and log["terms"][-1]["obj"] > 0 and [t["step"] for t in log["terms"]] == [2, 4]
