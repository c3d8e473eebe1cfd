"""Fast re-posing of the two arm chains for contact-aware refinement.

Refinement changes only the L/R collar, shoulder, elbow and wrist rotations (SMPL joints 13, 16,
18, 20 / 14, 17, 19, 21). Everything else is constant over the optimisation, so :class:`ArmPoser`

* runs the full FK of the body once (``BodyModel.forward``) and, per iteration, only the 4-step
  chain spine3 → collar → shoulder → elbow → wrist (→ hand joint), vectorised over both sides
  (no Python loop over the 24 joints);
* skins only the vertex subsets the energies read (hands/palms, the body-penetration vertices),
  and of those only the part that moves: linear blend skinning is linear in the per-joint
  transforms, so a vertex's position = Σ_{j ∉ arm} w_vj (G_j v + t_j) (constant, computed once)
  + Σ_{j ∈ arm} w_vj (G_j v + t_j) (8 joints, per iteration).

Backends with pose-dependent correctives (``BodyModel.has_pose_correctives()``, SMPL posedirs) move
every vertex slightly when an arm rotates; for them the subset is skinned over all 22 joints with the
subset's correctives (public ``BodyModel.pose_correctives(local, ids)``) and the arm-chain FK of this
module -- the same as ``BodyModel.skin(..., vertex_ids=ids)`` (which would redo the full FK every call)
and ``BodyModel.skin(...)[..., ids, :]`` for every backend (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from padhoi.body.constants import (
    ARM_JOINTS_LEFT,
    ARM_JOINTS_RIGHT,
    L_HAND,
    L_WRIST,
    NUM_SMPL_BODY_JOINTS,
    R_HAND,
    R_WRIST,
)
from padhoi.geometry.rotations import axis_angle_to_matrix
from padhoi.retarget.body_utils import BodyModelLike, pelvis_rest_offset

CHAIN_ROOT = 9  # spine3: parent of both collars
ARM_CHAINS: tuple[tuple[int, ...], tuple[int, ...]] = (ARM_JOINTS_LEFT, ARM_JOINTS_RIGHT)  # [left, right]
REFINED_JOINTS: tuple[int, ...] = tuple(sorted(ARM_JOINTS_LEFT + ARM_JOINTS_RIGHT))  # 13,14,16,17,18,19,20,21


@dataclass
class ArmPose:
    """One evaluation: ``local (T,21,3,3)``, ``joints (T,24,3)``, ``global_rot (T,22,3,3)`` (world) and
    the arm-joint transforms ``arm_rot (T,8,3,3)``/``arm_trans (T,8,3)`` in ``REFINED_JOINTS`` order."""

    local: torch.Tensor
    joints: torch.Tensor
    global_rot: torch.Tensor
    arm_rot: torch.Tensor
    arm_trans: torch.Tensor


class VertexSubset:
    """Vertices ``ids`` — ``(S,)`` (same for every frame) or ``(T, K)`` (per frame) — prepared for skinning.

    Stored coordinate-major (``rest_t (3,S) | (T,3,K)``, ``weights_t (J,S) | (T,J,K)``) so that the
    blend is one matrix product and the transform of the rest positions runs on contiguous rows."""

    def __init__(self, poser: ArmPoser, ids: torch.Tensor) -> None:
        self.ids = ids.long()
        self.per_frame = ids.ndim == 2
        rest = poser.rest_verts[self.ids]  # (S,3) | (T,K,3)
        self.rest_t = rest.transpose(-1, -2).contiguous()
        weights = poser.weights[self.ids]  # (S,22) | (T,K,22)
        if poser.has_correctives:  # correctives move every vertex: blend all 22 joints every time
            self.weights_t = weights.transpose(-1, -2).contiguous()
            self.static_t = self.folded = None
        else:
            self.weights_t = weights[..., poser.arm_cols].transpose(-1, -2).contiguous()  # (8,S) | (T,8,K)
            # LBS folded into one product: x_i = Σ_{a,j} M[i, a·J+j] · (w_j r_a), r_3 = 1 (see _blend_matrix)
            ones = torch.ones_like(self.rest_t[..., :1, :])
            r_aug = torch.cat([self.rest_t, ones], -2)  # (4,S) | (T,4,K)
            self.folded = (self.weights_t.unsqueeze(-3) * r_aug.unsqueeze(-2)).flatten(
                -3, -2
            )  # (4·8,S) | (T,4·8,K)
            w_static = weights.clone()
            w_static[..., poser.arm_cols] = 0.0
            self.static_t = _lbs_t(
                self.rest_t,
                w_static.transpose(-1, -2),
                poser.joints0[:, :NUM_SMPL_BODY_JOINTS],
                poser.grot0,
                poser.rest[:NUM_SMPL_BODY_JOINTS],
            )


class ArmPoser:
    """Poses the body for arm offsets ``delta (T, 8, 3)`` (axis-angle, ``REFINED_JOINTS`` order, applied on
    the right: ``R_j ← R_j · exp(Δθ_j)``) with the pelvis joint at ``pelvis (T,3)`` world."""

    def __init__(
        self,
        body: BodyModelLike,
        pelvis: torch.Tensor,
        root_rot: torch.Tensor,
        local_rot: torch.Tensor,
        betas: torch.Tensor,
    ) -> None:
        self.body, self.local0 = body, local_rot
        with torch.no_grad():
            self.offset = pelvis_rest_offset(body, betas)
            self.root_trans = pelvis - self.offset
            out = body.forward(self.root_trans, root_rot, local_rot, betas)
            self.joints0, self.grot0 = out.joints, out.global_rot  # (T,24,3), (T,22,3,3)
            self.rest = body.rest_joints(betas).to(pelvis.dtype)  # (24,3)
            self.rest_verts = body.rest_vertices(betas).to(pelvis.dtype)  # (V,3)
        self.root_rot, self.betas = root_rot, betas
        self.weights = body.weights.to(pelvis.dtype)  # (V,22)
        self.has_correctives = body.has_pose_correctives()
        chain = torch.tensor(ARM_CHAINS)  # (2,4)
        parent = torch.cat([torch.full((2, 1), CHAIN_ROOT), chain[:, :-1]], 1)
        self.chain = chain
        self.bones = self.rest[chain] - self.rest[parent]  # (2,4,3)
        self.hand_bones = self.rest[[L_HAND, R_HAND]] - self.rest[[L_WRIST, R_WRIST]]  # (2,3)
        self.delta_idx = torch.tensor(
            [[REFINED_JOINTS.index(j) for j in side] for side in ARM_CHAINS]
        )  # (2,4)
        self.refined = torch.tensor(REFINED_JOINTS)
        self.local_refined0 = local_rot[:, self.refined - 1]  # (T,8,3,3)
        # REFINED_JOINTS order of the chain entries, to flatten (2,4) -> (8,)
        flat = chain.reshape(-1).tolist()
        self.chain_to_refined = torch.tensor([flat.index(j) for j in REFINED_JOINTS])
        self.arm_cols = self.refined  # skinning-weight columns of the refined joints
        self.joint_slots = torch.tensor(list(REFINED_JOINTS) + [L_HAND, R_HAND])

    def subset(self, ids: torch.Tensor) -> VertexSubset:
        with torch.no_grad():
            return VertexSubset(self, ids)

    def pose(self, delta: torch.Tensor) -> ArmPose:
        """FK of the refined pose (only the arm chains are recomputed)."""
        t = delta.shape[0]
        rot = axis_angle_to_matrix(delta)  # (T,8,3,3)
        local_refined = self.local_refined0 @ rot
        loc = local_refined[:, self.delta_idx]  # (T,2,4,3,3)
        g = self.grot0[:, CHAIN_ROOT, None].expand(t, 2, 3, 3)
        p = self.joints0[:, CHAIN_ROOT, None].expand(t, 2, 3)
        gs, ps = [], []
        for k in range(loc.shape[2]):  # collar, shoulder, elbow, wrist (both sides at once)
            p = p + (g @ self.bones[:, k, :, None])[..., 0]
            g = g @ loc[:, :, k]
            gs.append(g)
            ps.append(p)
        hand = p + (g @ self.hand_bones[..., None])[..., 0]  # (T,2,3)
        arm_rot = torch.stack(gs, 2).reshape(t, 8, 3, 3)[:, self.chain_to_refined]
        arm_trans = torch.stack(ps, 2).reshape(t, 8, 3)[:, self.chain_to_refined]
        joints = self.joints0.index_copy(1, self.joint_slots, torch.cat([arm_trans, hand], 1))
        grot = self.grot0.index_copy(1, self.refined, arm_rot)
        local = self.local0.index_copy(1, self.refined - 1, local_refined)
        return ArmPose(local, joints, grot, arm_rot, arm_trans)

    def skin(self, pose: ArmPose, subset: VertexSubset) -> torch.Tensor:
        """World positions ``(T, S, 3)`` / ``(T, K, 3)`` of ``subset`` in ``pose`` (equals ``body.skin`` there)."""
        if self.has_correctives:  # = body.skin(..., vertex_ids=subset.ids), reusing this pose's FK
            corr = self.body.pose_correctives(pose.local, subset.ids)  # (T,S,3) | (T,K,3)
            rest_t = subset.rest_t + corr.transpose(-1, -2)
            out = _lbs_t(
                rest_t,
                subset.weights_t,
                pose.joints[:, :NUM_SMPL_BODY_JOINTS],
                pose.global_rot,
                self.rest[:NUM_SMPL_BODY_JOINTS],
            )
            return out.transpose(-1, -2).contiguous()
        m = _blend_matrix(pose.arm_trans, pose.arm_rot, self.rest[self.refined])  # (T,3,4·8)
        out = subset.static_t + m @ subset.folded
        return out.transpose(-1, -2).contiguous()  # downstream reductions over xyz are slow on strided views


def _blend_matrix(joints: torch.Tensor, grot: torch.Tensor, rest_joints: torch.Tensor) -> torch.Tensor:
    """``M (T, 3, 4·J)`` with ``M[t, i, a·J + j] = G_j[i, a]`` (a < 3) and ``t_j[i]`` (a = 3), where
    ``t_j = p_j − G_j J_j``: LBS of rest point r with weights w is ``M @ (w ⊗ [r, 1])``."""
    trans = joints - (grot @ rest_joints[:, :, None])[..., 0]  # (T,J,3)
    return torch.cat([grot.permute(0, 2, 3, 1), trans.transpose(1, 2)[:, :, None]], 2).flatten(2)


def _lbs_t(
    rest_t: torch.Tensor,
    weights_t: torch.Tensor,
    joints: torch.Tensor,
    grot: torch.Tensor,
    rest_joints: torch.Tensor,
) -> torch.Tensor:
    """Linear blend skinning over a joint subset, coordinate-major: ``rest_t (3,S) | (T,3,S)``,
    ``weights_t (J,S) | (T,J,S)``, posed ``joints (T,J,3)``, ``grot (T,J,3,3)`` and rest ``rest_joints (J,3)``
    → ``(T,3,S)``. Elementwise on contiguous rows: a bmm of millions of 3×3 @ 3×1 products is several
    times slower on CPU, and ``unbind`` is cheap in backward (strided slices scatter into zeros)."""
    t, j = joints.shape[:2]
    trans = joints - (grot @ rest_joints[:, :, None])[..., 0]
    m = (
        torch.cat([grot.transpose(-1, -2), trans[..., None, :]], -2).reshape(t, j, 12).transpose(1, 2)
    )  # (T,12,J)
    if weights_t.ndim == 2:  # one (T·12, J) @ (J, S) product (a broadcast matmul would run T small ones)
        mv = (m.reshape(t * 12, j) @ weights_t).view(t, 12, -1)
    else:
        mv = m @ weights_t  # (T,12,S): blended [rotation columns 0..2 | translation]
    c0, c1, c2, tr = mv.unflatten(1, (4, 3)).unbind(1)  # (T,3,S) each
    x, y, z = rest_t.unbind(-2)
    if rest_t.ndim == 3:
        x, y, z = x[:, None], y[:, None], z[:, None]
    return c0 * x + c1 * y + c2 * z + tr


__all__ = ["ArmPoser", "ArmPose", "VertexSubset", "REFINED_JOINTS", "ARM_CHAINS"]
