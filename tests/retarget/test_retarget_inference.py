"""Coarse-retargeter inference fast path (issue 21): the shared-window forward and multi-episode batching
against the former per-window loop (a plain ``model.forward`` on every window, reproduced here)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from retarget_fixtures import reference_predict_rotations, synthetic_motion

from padhoi.retarget.configuration_retarget import CoarseModelConfig
from padhoi.retarget.modeling_retarget import (
    CoarseRetargeter,
    predict_rotations,
    predict_rotations_many,
)


def _model(num_layers: int, positional: bool, seed: int = 0) -> CoarseRetargeter:
    """A tiny random model with non-trivial positional embedding and feature normalisation; the 6D heads' biases
    lean towards the identity (well-conditioned Gram-Schmidt, as a trained model's outputs; a random head's near-zero
    6D vectors would amplify float rounding into the rotation matrices)."""
    torch.manual_seed(seed)
    model = CoarseRetargeter(
        CoarseModelConfig(
            window=8,
            embed_dim=32,
            num_heads=4,
            ff_dim=64,
            num_layers=num_layers,
            positional_encoding=positional,
        )
    ).eval()
    with torch.no_grad():
        if model.pos_embed is not None:
            model.pos_embed.normal_(0.0, 0.5)
        model.set_normalisation(torch.randn(270) * 0.1, torch.rand(270) + 0.5)
        eye6 = torch.tensor([2.0, 0, 0, 0, 2.0, 0])
        model.root_head[2].bias.copy_(eye6)
        model.pose_head[2].bias.copy_(eye6.repeat(21))
    return model


@pytest.mark.parametrize("num_layers", [1, 3])
@pytest.mark.parametrize("positional", [True, False])
@pytest.mark.parametrize("decode_frames", [1, 3])
def test_shared_window_path_equals_the_per_window_loop(num_layers, positional, decode_frames):
    model = _model(num_layers, positional)
    feats = torch.randn(29, 270)
    ref_root, ref_local = reference_predict_rotations(model, feats, 7, decode_frames)
    for batch in (1, 5, 1024):
        root, local = predict_rotations(model, feats, batch, decode_frames)
        assert root.shape == (29, 3, 3) and local.shape == (29, 21, 3, 3)
        torch.testing.assert_close(root, ref_root, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(local, ref_local, atol=1e-5, rtol=1e-5)
    # the plain per-window path of the new code (shared=False) agrees as well
    root, local = predict_rotations(model, feats, 4, decode_frames, shared=False)
    torch.testing.assert_close(local, ref_local, atol=1e-5, rtol=1e-5)


def test_many_episodes_equal_one_by_one_including_episodes_shorter_than_a_window():
    model = _model(2, True)
    lengths = (1, 3, 8, 23)  # window = 8: the first two are all padding but their own frames
    feats = [torch.randn(t, 270) for t in lengths]
    for k in (1, 3):
        many = predict_rotations_many(model, feats, batch_size=6, decode_frames=k)
        assert len(many) == len(lengths)
        for f, (root, local) in zip(feats, many, strict=True):
            ref_root, ref_local = reference_predict_rotations(model, f, 7, k)
            torch.testing.assert_close(root, ref_root, atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(local, ref_local, atol=1e-5, rtol=1e-5)
    assert predict_rotations_many(model, []) == []


def test_bf16_is_opt_in_and_close_to_float32():
    model = _model(2, True)
    feats = torch.randn(40, 270)
    root, local = predict_rotations(model, feats)
    root_b, local_b = predict_rotations(model, feats, bf16=True)
    assert root_b.dtype == torch.float32 and local_b.shape == local.shape
    diff = float((local_b - local).abs().max())
    assert 0 < diff < 0.05  # bf16 rounding: not bit-equal, but close (rotation-matrix entries)
    eye = torch.eye(3).expand_as(local_b)
    torch.testing.assert_close(local_b @ local_b.transpose(-1, -2), eye, atol=1e-5, rtol=0)


def test_outputs_are_ordinary_tensors_usable_in_autograd():
    """The forward runs under inference_mode; what it returns must still enter autograd graphs (the refinement
    multiplies the coarse rotations with its optimised deltas)."""
    model = _model(1, True)
    root, local = predict_rotations(model, torch.randn(10, 270))
    assert not root.is_inference() and not local.is_inference()
    delta = torch.zeros(3, 3, requires_grad=True)
    (local @ (torch.eye(3) + delta)).sum().backward()
    assert delta.grad is not None and torch.isfinite(delta.grad).all()


def test_coarse_retarget_many_equals_one_by_one(tiny_body):
    from padhoi.retarget.apply import coarse_retarget, coarse_retarget_many
    from padhoi.retarget.paired import Clip, humanoid_playback

    model = _model(2, True)
    betas = np.zeros(tiny_body.num_betas, np.float32)
    offset = np.array([0.0, 0.01, -0.02], np.float32)
    episodes = []
    for i, t in enumerate((12, 30)):
        _, _, pos, quat = humanoid_playback(Clip(f"e{i}", 30.0, *synthetic_motion(t, i)), tiny_body, betas)
        episodes.append((pos, quat, 30.0))
    many = coarse_retarget_many(model, tiny_body, betas, offset, episodes, batch_size=5)
    for (pos, quat, fps), pose in zip(episodes, many, strict=True):
        one = coarse_retarget(model, tiny_body, betas, offset, pos, quat, fps)
        assert pose.joints.shape == (pos.shape[0], 24, 3)
        for a, b in zip(
            (pose.pelvis, pose.root_rot, pose.local_rot, pose.joints),
            (one.pelvis, one.root_rot, one.local_rot, one.joints),
            strict=True,
        ):
            torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
