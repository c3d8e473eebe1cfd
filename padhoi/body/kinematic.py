"""The SMPL-22 (+2 hand joints) kinematic body model interface shared by every backend.

Canonical body frame (all backends): Z-up, the body faces +X, its left is +Y — the same frame as
the 15-body physics humanoid's rest pose. **Identity local rotations mean the SMPL T-pose** (arms
horizontal along ±Y, palms down, legs straight) and every joint frame is then aligned with the
canonical frame, so a joint's global rotation equals the rotation of that body part away from
the T-pose. ``root_trans`` is the **world position of the pelvis joint** (not SMPL's ``transl``).

Forward kinematics (torch, batched over any leading dims, differentiable)::

    G_0 = root_rot,           p_0 = root_trans
    G_j = G_parent(j) @ R_j,  p_j = p_parent(j) + G_parent(j) @ (J_j - J_parent(j))   j = 1..21
    p_22/23 (hand joints) = p_wrist + G_wrist @ (J_hand - J_wrist)

with ``J`` the rest (T-pose) joints of the shape ``betas``. Skinning is linear blend skinning of
the backend's T-pose mesh with per-vertex weights over the 22 rotating joints.
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import torch

from padhoi.body.configuration_body import BodyConfig
from padhoi.body.constants import L_WRIST, NUM_SMPL_BODY_JOINTS, NUM_SMPL_JOINTS, R_WRIST, SMPL_PARENTS

VERTEX_SET_NAMES = ("left_palm", "right_palm", "left_hand", "right_hand")


@dataclass
class BodyOutput:
    """FK result: ``joints (..., 24, 3)`` world positions (m), ``global_rot (..., 22, 3, 3)`` world rotations."""

    joints: torch.Tensor
    global_rot: torch.Tensor


def forward_kinematics(
    rest_joints: torch.Tensor, root_trans: torch.Tensor, root_rot: torch.Tensor, local_rot: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """SMPL-22 FK. ``rest_joints (..., 24, 3)`` T-pose joints in the canonical frame,
    ``root_trans (..., 3)`` world pelvis, ``root_rot (..., 3, 3)``, ``local_rot (..., 21, 3, 3)``
    -> ``joints (..., 24, 3)``, ``global_rot (..., 22, 3, 3)``; leading dims broadcast."""
    parents = SMPL_PARENTS
    offsets = rest_joints[..., 1:, :] - rest_joints[..., list(parents[1:]), :]  # (..., 23, 3)
    rots: list[torch.Tensor] = [root_rot]
    pos: list[torch.Tensor] = [root_trans]
    for j in range(1, NUM_SMPL_JOINTS):
        p = parents[j]
        pos.append(pos[p] + (rots[p] @ offsets[..., j - 1, :, None])[..., 0])
        if j < NUM_SMPL_BODY_JOINTS:
            rots.append(rots[p] @ local_rot[..., j - 1, :, :])
    shape = torch.broadcast_shapes(*[r.shape for r in rots])
    pshape = torch.broadcast_shapes(*[q.shape for q in pos])
    global_rot = torch.stack([r.expand(shape) for r in rots], -3)
    joints = torch.stack([q.expand(pshape) for q in pos], -2)
    return joints, global_rot


def bone_offsets(
    joints: torch.Tensor, global_rot: torch.Tensor, valid: torch.Tensor | None = None
) -> torch.Tensor:
    """Rest T-pose joints ``(..., 24, 3)`` (pelvis at 0, canonical frame) read off a motion: each bone
    ``R_parentᵀ (p_j − p_parent)`` averaged over the valid frames (a rigid skeleton has one), chained down the tree.
    ``joints (..., T, 24, 3)``, ``global_rot (..., T, 22, 3, 3)``, ``valid (..., T)`` (None = all); the result feeds
    :func:`forward_kinematics` as ``rest_joints``."""
    parents = list(SMPL_PARENTS[1:])
    bone = joints[..., 1:, :] - joints[..., parents, :]
    local = torch.einsum("...jki,...jk->...ji", global_rot[..., parents, :, :], bone)  # (..., T, 23, 3)
    v = (
        torch.ones(local.shape[:-2], dtype=local.dtype, device=local.device)
        if valid is None
        else valid.to(local.dtype)
    )
    mean = (local * v[..., None, None]).sum(-3) / v.sum(-1)[..., None, None].clamp_min(1.0)  # (..., 23, 3)
    rest = [torch.zeros_like(mean[..., 0, :])]
    for j in range(1, NUM_SMPL_JOINTS):
        rest.append(rest[SMPL_PARENTS[j]] + mean[..., j - 1, :])
    return torch.stack(rest, -2)


def local_from_global(global_rot: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """``(..., 21, 3, 3)`` joints 1..21 relative to their parent (``R_parentᵀ R_j``) from ``global_rot (..., 22, 3, 3)``;
    a torch tensor or a numpy array in, the same out."""
    parents = list(SMPL_PARENTS[1:NUM_SMPL_BODY_JOINTS])
    return global_rot[..., parents, :, :].swapaxes(-1, -2) @ global_rot[..., 1:NUM_SMPL_BODY_JOINTS, :, :]


def linear_blend_skinning(
    rest_verts: torch.Tensor,
    rest_joints: torch.Tensor,
    weights: torch.Tensor,
    joints: torch.Tensor,
    global_rot: torch.Tensor,
) -> torch.Tensor:
    """LBS: ``rest_verts (..., V, 3)``, ``rest_joints (..., 24, 3)``, ``weights (V, 22)``,
    posed ``joints (..., 24, 3)`` / ``global_rot (..., 22, 3, 3)`` -> ``(..., V, 3)`` world vertices."""
    g = global_rot
    t = joints[..., :NUM_SMPL_BODY_JOINTS, :] - (g @ rest_joints[..., :NUM_SMPL_BODY_JOINTS, :, None])[..., 0]
    m = torch.cat([g.flatten(-2), t], -1)  # (..., 22, 12)
    mv = weights @ m  # (..., V, 12)
    r = mv[..., :9].unflatten(-1, (3, 3))
    return (r @ rest_verts[..., None])[..., 0] + mv[..., 9:]


def _gather_vertices(x: torch.Tensor, ids: torch.Tensor) -> torch.Tensor:
    """``x (..., V, 3)``, per-frame ``ids (..., K)`` -> ``(..., K, 3)``."""
    return torch.gather(x, -2, ids[..., None].expand(*ids.shape, x.shape[-1]))


def vertex_normals(verts: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Area-weighted unit vertex normals of ``verts (V, 3)`` with ``faces (F, 3)``."""
    v0, v1, v2 = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    fn = torch.linalg.cross(v1 - v0, v2 - v0, dim=-1)
    vn = torch.zeros_like(verts)
    for k in range(3):
        vn.index_add_(0, faces[:, k], fn)
    return vn / vn.norm(dim=-1, keepdim=True).clamp_min(1e-12)


class BodyModel(ABC):
    """Abstract SMPL-22 body: FK, skinning, named vertex sets, shape parameters (``betas``).

    Subclasses provide the T-pose mesh/joints of a shape (``_shaped``), skinning weights over the
    22 rotating joints and, optionally, pose-dependent corrective offsets.
    """

    num_betas: int
    parents: tuple[int, ...] = SMPL_PARENTS
    faces: torch.Tensor  # (F, 3) long
    weights: torch.Tensor  # (V, 22) skinning weights, rows sum to 1
    dtype: torch.dtype
    backend_name: str = "abstract"

    # ------------------------------------------------------------------ backend hooks
    @abstractmethod
    def _shaped(
        self, betas: torch.Tensor | None, with_vertices: bool
    ) -> tuple[torch.Tensor | None, torch.Tensor]:
        """T-pose ``(verts (..., V, 3) | None, joints (..., 24, 3))`` of ``betas (..., num_betas)`` (None = mean)."""

    def _pose_correctives(self, local_rot: torch.Tensor) -> torch.Tensor | None:
        """Optional pose-dependent offsets ``(..., V, 3)`` in the canonical frame (SMPL posedirs)."""
        return None

    # ------------------------------------------------------------------ public API
    @property
    def num_vertices(self) -> int:
        return int(self.weights.shape[0])

    def _check_betas(self, betas: torch.Tensor | None) -> torch.Tensor | None:
        if betas is None:
            return None
        if not isinstance(betas, torch.Tensor):
            betas = torch.as_tensor(np.asarray(betas), dtype=self.dtype)
        if betas.shape[-1] != self.num_betas:
            raise ValueError(
                f"betas: last dim is {betas.shape[-1]} but the {self.backend_name} body model has "
                f"num_betas={self.num_betas}; pass (..., {self.num_betas}) or None for the mean shape"
            )
        return betas.to(self.dtype)

    def rest_joints(self, betas: torch.Tensor | None = None) -> torch.Tensor:
        """T-pose joints in the canonical frame: ``(24, 3)`` for None/``(num_betas,)``, else ``(..., 24, 3)``."""
        _, joints = self._shaped(self._check_betas(betas), with_vertices=False)
        return joints

    def rest_vertices(self, betas: torch.Tensor | None = None) -> torch.Tensor:
        """T-pose mesh in the canonical frame, ``(V, 3)`` or ``(..., V, 3)``."""
        verts, _ = self._shaped(self._check_betas(betas), with_vertices=True)
        assert verts is not None
        return verts

    def _check_pose(self, root_trans, root_rot, local_rot):
        def t(x, name, tail):
            if not isinstance(x, torch.Tensor):
                x = torch.as_tensor(np.asarray(x), dtype=self.dtype)
            if tuple(x.shape[x.ndim - len(tail) :]) != tail or x.ndim < len(tail):
                raise ValueError(
                    f"{name}: expected shape (..., {', '.join(map(str, tail))}), got {tuple(x.shape)}"
                )
            return x.to(self.dtype)

        return (
            t(root_trans, "root_trans", (3,)),
            t(root_rot, "root_rot", (3, 3)),
            t(local_rot, "local_rot", (21, 3, 3)),
        )

    def forward(
        self,
        root_trans: torch.Tensor,
        root_rot: torch.Tensor,
        local_rot: torch.Tensor,
        betas: torch.Tensor | None = None,
    ) -> BodyOutput:
        """FK. ``root_trans (..., 3)`` world pelvis (m), ``root_rot (..., 3, 3)``, ``local_rot (..., 21, 3, 3)``
        (joints 1..21 relative to the parent), ``betas (..., num_betas) | None``."""
        root_trans, root_rot, local_rot = self._check_pose(root_trans, root_rot, local_rot)
        rest = self.rest_joints(betas)
        joints, global_rot = forward_kinematics(rest, root_trans, root_rot, local_rot)
        return BodyOutput(joints=joints, global_rot=global_rot)

    __call__ = forward

    def skin(
        self,
        root_trans: torch.Tensor,
        root_rot: torch.Tensor,
        local_rot: torch.Tensor,
        betas: torch.Tensor | None = None,
        vertex_ids: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Skinned world vertices ``(..., V, 3)`` (same arguments as ``forward``). Memory ~ 48 bytes × V per frame.

        ``vertex_ids`` skins only a subset and returns ``skin(...)[..., vertex_ids, :]``: a LongTensor ``(S,)``
        (the same vertices in every frame) -> ``(..., S, 3)``, or ``(..., K)`` with the pose's leading dims
        (per-frame vertices) -> ``(..., K, 3)``.
        """
        root_trans, root_rot, local_rot = self._check_pose(root_trans, root_rot, local_rot)
        verts, rest = self._shaped(self._check_betas(betas), with_vertices=True)
        assert verts is not None
        joints, global_rot = forward_kinematics(rest, root_trans, root_rot, local_rot)
        if vertex_ids is None:
            corr = self._pose_correctives(local_rot)
            if corr is not None:
                verts = verts + corr
            return linear_blend_skinning(verts, rest, self.weights, joints, global_rot)
        ids = self._check_vertex_ids(vertex_ids, joints.shape[:-2])
        if ids.ndim == 1:
            verts, weights = verts[..., ids, :], self.weights[ids]
        else:  # per frame: gather along the vertex axis
            verts = _gather_vertices(verts.expand(*ids.shape[:-1], *verts.shape[-2:]), ids)
            weights = self.weights[ids]  # (..., K, 22)
        corr = self._corrective_subset(local_rot, ids)
        if corr is not None:
            verts = verts + corr
        return linear_blend_skinning(verts, rest, weights, joints, global_rot)

    def pose_correctives(
        self, local_rot: torch.Tensor, vertex_ids: torch.Tensor | None = None
    ) -> torch.Tensor | None:
        """Pose-dependent corrective offsets in the canonical (rest) frame, added to the shaped rest mesh
        before LBS: ``(..., V, 3)``, or of ``vertex_ids`` (``(S,)`` -> ``(..., S, 3)``, per-frame ``(..., K)``
        -> ``(..., K, 3)``); None when the backend has none (see ``has_pose_correctives``).
        ``local_rot (..., 21, 3, 3)`` as in ``forward``."""
        local_rot = self._check_pose(
            torch.zeros(3, dtype=self.dtype), torch.eye(3, dtype=self.dtype), local_rot
        )[2]
        if vertex_ids is None:
            return self._pose_correctives(local_rot)
        return self._corrective_subset(local_rot, self._check_vertex_ids(vertex_ids, local_rot.shape[:-3]))

    def _corrective_subset(self, local_rot: torch.Tensor, ids: torch.Tensor) -> torch.Tensor | None:
        corr = self._pose_correctives(local_rot)
        if corr is None:
            return None
        if ids.ndim == 1:
            return corr[..., ids, :]
        return _gather_vertices(corr.expand(*ids.shape[:-1], *corr.shape[-2:]), ids)

    def has_pose_correctives(self) -> bool:
        """Whether skinning adds pose-dependent corrective offsets (SMPL posedirs): then every vertex moves
        slightly when any joint rotates; without them a vertex moves only with the joints that weight it."""
        eye = torch.eye(3, dtype=self.dtype).expand(1, NUM_SMPL_BODY_JOINTS - 1, 3, 3)
        return self._pose_correctives(eye) is not None

    def _check_vertex_ids(self, vertex_ids, pose_lead: tuple[int, ...]) -> torch.Tensor:
        ids = torch.as_tensor(vertex_ids)
        if ids.dtype not in (torch.int64, torch.int32) or ids.ndim == 0:
            raise ValueError(
                f"vertex_ids: expected an integer tensor (S,) or (..., K), got dtype {ids.dtype}, shape {tuple(ids.shape)}"
            )
        if ids.ndim > 1 and tuple(ids.shape[:-1]) != tuple(pose_lead):
            raise ValueError(
                f"vertex_ids: per-frame ids need the pose's leading dims {tuple(pose_lead)} + (K,), got {tuple(ids.shape)}; "
                "pass (S,) for the same vertices in every frame"
            )
        if ids.numel() and (int(ids.min()) < 0 or int(ids.max()) >= self.num_vertices):
            raise ValueError(
                f"vertex_ids: indices must lie in [0, {self.num_vertices}), got [{int(ids.min())}, {int(ids.max())}]"
            )
        return ids.long()

    # ------------------------------------------------------------------ vertex sets
    def _build_vertex_sets(self) -> dict[str, torch.Tensor]:
        """Hand = vertices driven mostly by the wrist (incl. merged fingers) lying beyond the wrist joint
        along the arm; palm = hand vertices whose T-pose normal points down (-Z: SMPL T-pose palms face down)."""
        with torch.no_grad():
            verts, joints = self._shaped(None, with_vertices=True)
            assert verts is not None
            normals = vertex_normals(verts, self.faces)
            dominant = self.weights.argmax(-1)
            sets: dict[str, torch.Tensor] = {}
            for side, wrist, sign in (("left", L_WRIST, 1.0), ("right", R_WRIST, -1.0)):
                beyond = sign * (verts[:, 1] - joints[wrist, 1]) > -0.01
                hand = (dominant == wrist) & beyond
                palm = hand & (normals[:, 2] < -0.5)
                if int(hand.sum()) == 0 or int(palm.sum()) == 0:
                    raise RuntimeError(
                        f"{self.backend_name} body model: found no {side} hand/palm vertices; the model's "
                        "T-pose or skinning weights look wrong"
                    )
                sets[f"{side}_hand"] = torch.nonzero(hand)[:, 0]
                sets[f"{side}_palm"] = torch.nonzero(palm)[:, 0]
        return sets

    def vertex_ids(self, name: str) -> torch.Tensor:
        """LongTensor of vertex indices for ``name`` in {left_palm, right_palm, left_hand, right_hand}."""
        if name not in VERTEX_SET_NAMES:
            raise KeyError(f"vertex_ids: unknown set {name!r}; choose one of {VERTEX_SET_NAMES}")
        if getattr(self, "_vertex_sets", None) is None:
            self._vertex_sets = self._build_vertex_sets()
        return self._vertex_sets[name]


_CACHE: dict[str, BodyModel] = {}
_LOCK = threading.Lock()


def load_body_model(cfg: BodyConfig) -> BodyModel:
    """Build (or fetch from the per-process cache) the body model ``cfg`` describes."""
    key = cfg.model_dump_json()
    with _LOCK:
        if key in _CACHE:
            return _CACHE[key]
        if cfg.backend == "smplx":
            from padhoi.body.smplx_backend import SmplxBody

            model: BodyModel = SmplxBody.from_config(cfg)
        elif cfg.backend == "anny":
            from padhoi.body.anny_backend import AnnyBody

            model = AnnyBody.from_config(cfg)
        else:  # pragma: no cover - pydantic restricts the literal
            raise ValueError(f"body.backend: unknown backend {cfg.backend!r}; use 'anny' or 'smplx'")
        _CACHE[key] = model
        return model


__all__ = [
    "BodyModel",
    "BodyOutput",
    "load_body_model",
    "forward_kinematics",
    "linear_blend_skinning",
    "VERTEX_SET_NAMES",
]
