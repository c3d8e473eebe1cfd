"""padhoi.dataset.features: layout, canonicalisation round trips (numpy/torch), condition masks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from padhoi.body.constants import SMPL_PARENTS
from padhoi.dataset import features as F
from padhoi.geometry.rotations import axis_angle_to_matrix, heading_angle, matrix_to_rot6d, yaw_matrix


def _sequence(t: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    joints = rng.normal(size=(t, 24, 3)) + np.array([2.0, -1.0, 0.9])
    rot6d = matrix_to_rot6d(axis_angle_to_matrix(rng.normal(size=(t, 22, 3))))
    obj_t = rng.normal(size=(t, 3))
    obj_r = axis_angle_to_matrix(rng.normal(size=(t, 3)))
    contacts = rng.random((t, 4)) > 0.5
    return joints, rot6d, obj_t, obj_r, contacts


def test_layout_and_split_round_trip() -> None:
    joints, rot6d, obj_t, obj_r, c = _sequence()
    f = F.sequence_to_features(joints, rot6d, obj_t, obj_r, c)
    assert f.shape == (12, F.FEATURE_DIM_WITH_CONTACTS)
    assert F.sequence_to_features(joints, rot6d, obj_t, obj_r).shape == (12, F.FEATURE_DIM)
    np.testing.assert_allclose(f[:, F.OBJ_ROT].reshape(12, 3, 3), obj_r)  # row-major
    np.testing.assert_allclose(f[:, 12 + 3 * 22 : 12 + 3 * 23], joints[:, 22])  # joint-major
    parts = F.features_to_sequence(f)
    np.testing.assert_allclose(parts["joints"], joints)
    np.testing.assert_allclose(parts["global_rot6d"], rot6d)
    np.testing.assert_allclose(parts["contacts"], c.astype(float))
    hands_only = F.sequence_to_features(joints, rot6d, obj_t, obj_r, c[:, :2])
    assert np.all(hands_only[:, 218:] == 0) and np.array_equal(hands_only[:, 216:218], c[:, :2].astype(float))
    with pytest.raises(ValueError, match="joints has shape"):
        F.sequence_to_features(joints[:, :22], rot6d, obj_t, obj_r)
    with pytest.raises(ValueError, match="last dim is 100"):
        F.canonicalize_window(np.zeros((4, 100)))


def test_canonical_frame_properties_and_inverse() -> None:
    f = F.sequence_to_features(*_sequence())
    fc, canon = F.canonicalize_window(f)
    parts = F.features_to_sequence(fc)
    assert abs(float(heading_angle(parts["rot_mats"][0, 0]))) < 1e-9
    np.testing.assert_allclose(parts["joints"][0, 0, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(fc[:, F.JOINTS][:, 2::3], f[:, F.JOINTS][:, 2::3])  # heights untouched
    np.testing.assert_allclose(fc[:, F.CONTACTS], f[:, F.CONTACTS])
    np.testing.assert_allclose(F.decanonicalize(fc, canon), f, atol=1e-12)
    # rotations stay rotations
    r = F.features_to_sequence(fc)["obj_rot"]
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-9)


def test_canonical_features_invariant_to_world_yaw_and_shift() -> None:
    f = F.sequence_to_features(*_sequence(seed=2))
    rz = yaw_matrix(np.array(1.1))
    moved = F.decanonicalize(f, np.array([1.1, 3.0, -2.0]))  # a rigid yaw + xy shift of the world
    assert not np.allclose(moved, f)
    np.testing.assert_allclose(
        moved[:, F.OBJ_ROT].reshape(-1, 3, 3), rz @ f[:, F.OBJ_ROT].reshape(-1, 3, 3), atol=1e-12
    )
    np.testing.assert_allclose(F.canonicalize_window(moved)[0], F.canonicalize_window(f)[0], atol=1e-9)


def test_torch_batched_and_differentiable() -> None:
    f = np.stack([F.sequence_to_features(*_sequence(seed=s)) for s in range(3)])
    ft = torch.tensor(f, requires_grad=True)
    fc, canon = F.canonicalize_window(ft)
    assert fc.shape == (3, 12, 220) and canon.shape == (3, 3)
    for b in range(3):
        ref, ref_c = F.canonicalize_window(f[b])
        np.testing.assert_allclose(fc[b].detach().numpy(), ref, atol=1e-9)
        np.testing.assert_allclose(canon[b].detach().numpy(), ref_c, atol=1e-12)
    back = F.decanonicalize(fc, canon)
    back.sum().backward()
    assert ft.grad is not None and torch.isfinite(ft.grad).all()
    np.testing.assert_allclose(back.detach().numpy(), f, atol=1e-9)


def test_condition_mask() -> None:
    m = F.condition_mask(120, 120, 220)
    assert m[0, :216].all() and not m[0, 216:].any()
    assert m[119, :3].all() and m[119, 3:].sum() == 0
    for w in (29, 59, 89):
        assert m[w, :2].all() and m[w].sum() == 2
    assert m.sum() == 216 + 3 + 3 * 2
    short = F.condition_mask(120, 50, 216)
    assert short[49, :3].all() and short[29, :2].all() and not short[59].any() and not short[50:].any()
    with pytest.raises(ValueError, match="length=0"):
        F.condition_mask(120, 0)


def test_global_rotations_compose_the_tree() -> None:
    rng = np.random.default_rng(4)
    root = axis_angle_to_matrix(rng.normal(size=(5, 3)))
    local = axis_angle_to_matrix(rng.normal(size=(5, 21, 3)))
    g = F.global_rotations(root, local)
    np.testing.assert_allclose(g[:, 0], root)
    for j in (4, 12, 21):
        np.testing.assert_allclose(g[:, j], g[:, SMPL_PARENTS[j]] @ local[:, j - 1], atol=1e-12)


def test_project_to_rotation() -> None:
    r = axis_angle_to_matrix(np.random.default_rng(5).normal(size=(6, 3)))
    noisy = r + 0.01 * np.random.default_rng(6).normal(size=r.shape)
    p = F.project_to_rotation(noisy)
    np.testing.assert_allclose(np.linalg.det(p), 1.0, atol=1e-9)
    assert np.abs(p - r).max() < 0.05
