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

Backends with pose-dependent correctives (SMPL posedirs) move every vertex slightly when an arm
rotates; for them the subset is skinned in full with the correctives of the current pose, so the
result equals ``BodyModel.skin(...)[..., ids, :]`` for every backend (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from padhoi.body.constants import ARM_JOINTS_LEFT, ARM_JOINTS_RIGHT, L_HAND, L_WRIST, NUM_SMPL_BODY_JOINTS, R_HAND, R_WRIST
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
    """Vertices ``ids`` — ``(S,)`` (same for every frame) or ``(T, K)`` (per frame) — prepared for skinning."""

    def __init__(self, poser: "ArmPoser", ids: torch.Tensor) -> None:
        self.ids = ids.long()
        self.per_frame = ids.ndim == 2
        self.rest = poser.rest_verts[self.ids]  # (S,3) | (T,K,3)
        if poser.has_correctives:
            self.weights = poser.weights[self.ids]  # all 22 joints: correctives move every vertex
            self.static = None
        else:
            self.weights = poser.weights[self.ids][..., poser.arm_cols]  # (S,8) | (T,K,8)
            w_static = poser.weights[self.ids].clone()
            w_static[..., poser.arm_cols] = 0.0
            t0 = poser.joints0[:, :NUM_SMPL_BODY_JOINTS] - (poser.grot0 @ poser.rest[:NUM_SMPL_BODY_JOINTS, :, None])[..., 0]
            m0 = torch.cat([poser.grot0.flatten(-2), t0], -1)  # (T,22,12)
            mv = torch.einsum("tkj,tjc->tkc" if self.per_frame else "kj,tjc->tkc", w_static, m0)
            self.static = _apply_blended(mv, self.rest)


class ArmPoser:
    """Poses the body for arm offsets ``delta (T, 8, 3)`` (axis-angle, ``REFINED_JOINTS`` order, applied on
    the right: ``R_j ← R_j · exp(Δθ_j)``) with the pelvis joint at ``pelvis (T,3)`` world."""

    def __init__(self, body: BodyModelLike, pelvis: torch.Tensor, root_rot: torch.Tensor, local_rot: torch.Tensor,
                 betas: torch.Tensor) -> None:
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
        self.has_correctives = body._pose_correctives(local_rot[:1]) is not None
        chain = torch.tensor(ARM_CHAINS)  # (2,4)
        parent = torch.cat([torch.full((2, 1), CHAIN_ROOT), chain[:, :-1]], 1)
        self.chain = chain
        self.bones = self.rest[chain] - self.rest[parent]  # (2,4,3)
        self.hand_bones = self.rest[[L_HAND, R_HAND]] - self.rest[[L_WRIST, R_WRIST]]  # (2,3)
        self.delta_idx = torch.tensor([[REFINED_JOINTS.index(j) for j in side] for side in ARM_CHAINS])  # (2,4)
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
        eq = "tkj,tjc->tkc" if subset.per_frame else "kj,tjc->tkc"
        if self.has_correctives:
            corr = self.body._pose_correctives(pose.local)  # (T,V,3)
            if subset.per_frame:
                corr = torch.gather(corr, 1, subset.ids[..., None].expand(-1, -1, 3))
            else:
                corr = corr[:, subset.ids]
            rest = subset.rest + corr
            return _lbs(rest, subset.weights, pose.joints[:, :NUM_SMPL_BODY_JOINTS], pose.global_rot, self.rest[:NUM_SMPL_BODY_JOINTS], eq)
        moving = _lbs(subset.rest, subset.weights, pose.arm_trans, pose.arm_rot, self.rest[self.refined], eq)
        return subset.static + moving


def _lbs(rest: torch.Tensor, weights: torch.Tensor, joints: torch.Tensor, grot: torch.Tensor, rest_joints: torch.Tensor, eq: str) -> torch.Tensor:
    """LBS over a joint subset: ``rest (T|·,S,3)``, ``weights (T|·,S,J)``, posed ``joints (T,J,3)``, ``grot (T,J,3,3)``."""
    trans = joints - (grot @ rest_joints[:, :, None])[..., 0]
    m = torch.cat([grot.flatten(-2), trans], -1)  # (T,J,12)
    mv = torch.einsum(eq, weights, m)  # (T,S,12): blended [rotation rows | translation]
    return _apply_blended(mv, rest)


def _apply_blended(mv: torch.Tensor, rest: torch.Tensor) -> torch.Tensor:
    """``mv (T,S,12)`` blended transforms applied to ``rest (T|·,S,3)``; elementwise (a bmm of
    millions of 3×3 @ 3×1 products is several times slower on CPU)."""
    x, y, z = rest[..., 0:1], rest[..., 1:2], rest[..., 2:3]
    return mv[..., 0:9:3] * x + mv[..., 1:9:3] * y + mv[..., 2:9:3] * z + mv[..., 9:]


__all__ = ["ArmPoser", "ArmPose", "VertexSubset", "REFINED_JOINTS", "ARM_CHAINS"]
