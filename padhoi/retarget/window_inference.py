"""Fast exact inference of the coarse retargeter (:class:`padhoi.retarget.modeling_retarget.CoarseRetargeter`) over
sliding windows: what :func:`padhoi.retarget.modeling_retarget.predict_rotations_many` runs.

``CoarseRetargeter.forward`` re-embeds every frame once per window it appears in (W = 40 times). Here what is per frame
is computed once per frame — the normalisation and input ``Linear`` (the positional embedding is added after it),
and the first layer's q/k/v projection of ``embed + pos`` split as ``W·embed + (W·pos + b)`` — and the last layer
computes only the decoded tokens. Equal to the per-window forward to float rounding
(``tests/retarget/test_retarget_inference.py``); ``per_window_forward`` is the plain path for other layer kinds.
Shapes: features ``(P, 270)`` (episodes padded and concatenated), window starts ``(n,)``, outputs root 6D
``(n, last, 6)`` and local 6D ``(n, last, 21, 6)``.
"""

from __future__ import annotations

from typing import Any

import torch
from torch.nn import functional as F

from padhoi.retarget.modeling_retarget import NUM_LOCAL, CoarseRetargeter


def shared_path_supported(model: CoarseRetargeter) -> bool:
    """The shared-window path implements post-norm ReLU layers with packed q/k/v and no final encoder norm."""
    return model.encoder.norm is None and all(
        not layer.norm_first
        and getattr(layer, "activation_relu_or_gelu", 0) == 1
        and layer.self_attn._qkv_same_embed_dim
        and layer.self_attn.in_proj_bias is not None
        and layer.self_attn.batch_first
        for layer in model.encoder.layers
    )


class InferenceWeights:
    """The model's parameters as plain tensors in one dtype (cast once per call, not per forward)."""

    def __init__(self, model: CoarseRetargeter, dtype: torch.dtype) -> None:
        self.dtype = dtype
        cast = lambda p: p.detach().to(dtype)  # noqa: E731
        self.embed_w, self.embed_b = cast(model.embed.weight), cast(model.embed.bias)
        self.pos = None if model.pos_embed is None else cast(model.pos_embed[0])  # (W, d)
        self.layers = [
            {
                "in_w": cast(layer.self_attn.in_proj_weight),
                "in_b": cast(layer.self_attn.in_proj_bias),
                "out_w": cast(layer.self_attn.out_proj.weight),
                "out_b": cast(layer.self_attn.out_proj.bias),
                "n1": (cast(layer.norm1.weight), cast(layer.norm1.bias), layer.norm1.eps),
                "n2": (cast(layer.norm2.weight), cast(layer.norm2.bias), layer.norm2.eps),
                "l1_w": cast(layer.linear1.weight),
                "l1_b": cast(layer.linear1.bias),
                "l2_w": cast(layer.linear2.weight),
                "l2_b": cast(layer.linear2.bias),
                "heads": layer.self_attn.num_heads,
            }
            for layer in model.encoder.layers
        ]
        self.root = [cast(p) for p in model.root_head.parameters()]  # w0, b0, w2, b2
        self.pose = [cast(p) for p in model.pose_head.parameters()]


def _linear(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor | None, relu: bool = False) -> torch.Tensor:
    """``x (..., in) @ w (out, in)ᵀ + b`` (then ReLU when ``relu``), on CPU through oneDNN when it is there.

    oneDNN's fp32 GEMM is ~2× MKL's ``sgemm`` (what ``F.linear`` calls) on this AMD EPYC and fuses the ReLU;
    both are exact GEMMs (they differ by float summation order only)."""
    if _ONEDNN[0] and x.device.type == "cpu":
        try:
            return torch.ops.mkldnn._linear_pointwise(x, w, b, "relu" if relu else "none", [], "")
        except (RuntimeError, AttributeError):  # op missing / unsupported here: plain path from now on
            _ONEDNN[0] = False
    y = F.linear(x, w, b)
    return F.relu(y) if relu else y


_ONEDNN = [torch.backends.mkldnn.is_available()]


def _attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, heads: int) -> torch.Tensor:
    """Multi-head softmax attention: ``q (n, Lq, d)``, ``k``/``v (n, L, d)`` (heads side by side) → ``(n, Lq, d)``."""
    n, lq, d = q.shape
    split = lambda x: x.unflatten(-1, (heads, d // heads)).transpose(1, 2)  # noqa: E731  (n, heads, L, d/heads)
    # two batched matmuls + softmax: as fast as F.scaled_dot_product_attention in fp32 here, ~1.15x in bf16
    a = torch.softmax((split(q) * (d // heads) ** -0.5) @ split(k).transpose(-1, -2), -1)
    return (a @ split(v)).transpose(1, 2).reshape(n, lq, d)


def _encoder_layer(
    p: dict[str, Any], h: torch.Tensor, last: int | None, qkv: torch.Tensor | None = None
) -> torch.Tensor:
    """One post-norm ReLU ``TransformerEncoderLayer`` (eval: no dropout) on ``h (n, W, d)``.

    ``last``: only the last ``last`` tokens' outputs are computed (their queries attend to all W keys) →
    ``(n, last, d)``; None → all tokens ``(n, W, d)``. ``qkv (n, W, 3d)``: the packed in-projection of ``h``
    when already known (the first layer's, shared across windows)."""
    d = h.shape[-1]
    if qkv is None and last is None:
        qkv = _linear(h, p["in_w"], p["in_b"])
    if qkv is not None:
        q, k, v = qkv.split(d, -1)
        if last is not None:
            q = q[:, -last:]
    else:
        k, v = _linear(h, p["in_w"][d:], p["in_b"][d:]).split(d, -1)
        q = _linear(h[:, -last:], p["in_w"][:d], p["in_b"][:d])
    o = _linear(_attention(q, k, v, p["heads"]), p["out_w"], p["out_b"])
    res = h if last is None else h[:, -last:]
    x = F.layer_norm(res + o, (d,), *p["n1"])
    ff = _linear(_linear(x, p["l1_w"], p["l1_b"], relu=True), p["l2_w"], p["l2_b"])
    return F.layer_norm(x + ff, (d,), *p["n2"])


def _head(params: list[torch.Tensor], h: torch.Tensor) -> torch.Tensor:
    """``Linear → ReLU → Linear`` on ``h (..., d)``."""
    w0, b0, w2, b2 = params
    return _linear(_linear(h, w0, b0, relu=True), w2, b2)


CPU_WINDOW_CHUNK = 64  # windows per forward of the shared path on CPU (L2-sized working set; 1.15x vs 1024)


def shared_window_forward(
    model: CoarseRetargeter,
    weights: InferenceWeights,
    frames: torch.Tensor,
    starts: torch.Tensor,
    last: int,
    batch_size: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``CoarseRetargeter.forward`` on the windows ``frames[s : s + W]`` for ``s`` in ``starts (n,)`` of the (padded)
    raw features ``frames (P, 270)``, keeping the last ``last`` decoded frames → root 6D ``(n, last, 6)`` and local 6D
    ``(n, last, 21, 6)`` (float32).

    Equal to the per-window forward up to float rounding; what is per frame is computed once per frame: the
    normalisation and input ``Linear`` (the positional embedding is added after it), and the first layer's
    q/k/v projection of ``embed + pos`` split as ``W·embed + (W·pos + b)``. The last layer computes queries,
    attention output, feed-forward and norms of the last ``last`` tokens only (the only ones decoded).
    ``batch_size`` windows per forward, at most :data:`CPU_WINDOW_CHUNK` on CPU (results do not depend on it)."""
    dt, w = weights.dtype, model.config.window
    x = _linear(
        ((frames - model.feat_mean) / model.feat_std).to(dt), weights.embed_w, weights.embed_b
    )  # (P, d)
    first = weights.layers[0]
    qkv_frames = _linear(x, first["in_w"], None)  # (P, 3d), no bias
    pos = weights.pos if weights.pos is not None else x.new_zeros(w, x.shape[1])
    qkv_pos = _linear(pos, first["in_w"], first["in_b"])  # (W, 3d)
    offsets = torch.arange(w, device=frames.device)
    n_layers = len(weights.layers)
    roots, poses = [], []
    step = min(batch_size, CPU_WINDOW_CHUNK) if frames.device.type == "cpu" else batch_size
    for s in range(0, starts.shape[0], step):
        idx = starts[s : s + step, None] + offsets  # (b, W) frame index of every token
        h = x[idx]  # (b, W, d) gathered copies, the adds in place
        h += pos
        qkv = qkv_frames[idx]
        qkv += qkv_pos
        for i, p in enumerate(weights.layers):
            h = _encoder_layer(p, h, last if i == n_layers - 1 else None, qkv if i == 0 else None)
        roots.append(_head(weights.root, h).float())
        poses.append(_head(weights.pose, h).float().reshape(*h.shape[:2], NUM_LOCAL, 6))
    return torch.cat(roots), torch.cat(poses)


def per_window_forward(
    model: CoarseRetargeter,
    frames: torch.Tensor,
    starts: torch.Tensor,
    last: int,
    batch_size: int,
    dt: torch.dtype,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The plain path (any encoder layer kind): ``model.forward`` on gathered windows, batched; as
    :func:`shared_window_forward`."""
    offsets = torch.arange(model.config.window, device=frames.device)
    roots, poses = [], []
    with torch.autocast(frames.device.type, dtype=dt, enabled=dt != torch.float32):
        for s in range(0, starts.shape[0], batch_size):
            r6, p6 = model(frames[starts[s : s + batch_size, None] + offsets])
            roots.append(r6[:, -last:].float())
            poses.append(p6[:, -last:].float())
    return torch.cat(roots), torch.cat(poses)
