"""Thin helpers around the body layer's ``BodyModel`` used by every retargeting module.

The body layer (``padhoi.body``) owns FK and skinning; this file only fixes how the retargeter
places the root: a pose is given by the **world pelvis-joint position** ``(…, 3)`` instead of the
body model's ``root_trans``, so the code is independent of the backend's translation convention.
"""

from __future__ import annotations

from typing import Any, Protocol

import torch

from padhoi.body.constants import NUM_SMPL_BODY_JOINTS


class BodyModelLike(Protocol):
    """What the retargeter needs from ``padhoi.body.BodyModel``."""

    num_betas: int

    def forward(
        self,
        root_trans: torch.Tensor,
        root_rot: torch.Tensor,
        local_rot: torch.Tensor,
        betas: torch.Tensor | None = None,
    ) -> Any: ...

    def skin(
        self,
        root_trans: torch.Tensor,
        root_rot: torch.Tensor,
        local_rot: torch.Tensor,
        betas: torch.Tensor | None = None,
    ) -> torch.Tensor: ...

    def vertex_ids(self, name: str) -> Any: ...

    def rest_joints(self, betas: torch.Tensor | None = None) -> torch.Tensor: ...


def identity_pose(frames: int, dtype: torch.dtype = torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """Rest-pose rotations: root ``(T, 3, 3)`` and local ``(T, 21, 3, 3)`` identities."""
    eye = torch.eye(3, dtype=dtype)
    return eye.expand(frames, 3, 3).clone(), eye.expand(frames, NUM_SMPL_BODY_JOINTS - 1, 3, 3).clone()


def as_betas(betas: Any, body: BodyModelLike) -> torch.Tensor:
    """β as a float32 tensor ``(num_betas,)``; raises naming the field when the size is wrong."""
    b = torch.as_tensor(betas, dtype=torch.float32).reshape(-1)
    if b.numel() != body.num_betas:
        raise ValueError(
            f"betas has {b.numel()} entries but the body model expects num_betas={body.num_betas}; refit body_shape"
        )
    return b


def pelvis_rest_offset(body: BodyModelLike, betas: torch.Tensor) -> torch.Tensor:
    """World pelvis-joint position ``(3,)`` when ``root_trans = 0`` (rest pose; independent of root rotation)."""
    root_rot, local_rot = identity_pose(1, betas.dtype)
    out = body.forward(torch.zeros(1, 3, dtype=betas.dtype), root_rot, local_rot, betas)
    return out.joints[0, 0]


def forward_at_pelvis(
    body: BodyModelLike,
    pelvis: torch.Tensor,
    root_rot: torch.Tensor,
    local_rot: torch.Tensor,
    betas: torch.Tensor,
    offset: torch.Tensor | None = None,
    vertices: bool = False,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """FK with the pelvis joint placed at ``pelvis (…, 3)`` world.

    Returns ``joints (…, 24, 3)``, ``global_rot (…, 22, 3, 3)`` and, when ``vertices``, skinned
    vertices ``(…, V, 3)`` (world, metres). ``offset`` = :func:`pelvis_rest_offset` (computed when None).
    """
    if offset is None:
        offset = pelvis_rest_offset(body, betas)
    root_trans = pelvis - offset
    out = body.forward(root_trans, root_rot, local_rot, betas)
    verts = body.skin(root_trans, root_rot, local_rot, betas) if vertices else None
    return out.joints, out.global_rot, verts


def hand_vertex_ids(body: BodyModelLike) -> dict[str, torch.Tensor]:
    """Vertex index tensors of ``left_hand``, ``right_hand``, ``left_palm``, ``right_palm``."""
    return {
        k: torch.as_tensor(body.vertex_ids(k), dtype=torch.long)
        for k in ("left_hand", "right_hand", "left_palm", "right_palm")
    }
