"""Contact-aware refinement (docs/paper.md#contact-aware-refinement): arm offsets that put the hands on the object without penetration.

The object pose is frozen. The unknowns are axis-angle offsets Δθ ``(T, 8, 3)`` on the L/R collar,
shoulder, elbow and wrist (SMPL joints 13, 14, 16, 17, 18, 19, 20, 21), applied on the right:
``R_j ← R_j · exp(Δθ_j)``. Shape, root, spine, legs and hands stay fixed. All frames are optimised
at once (vectorised); φ is the object SDF (φ > 0 outside) evaluated in the object frame with
``p_obj = Rᵀ (p − t)``.

Masks (per frame t, hand h ∈ [left, right]), from the simulator contacts ``c (T, 2)``:
* ``d0[t,h]`` = min over the hand's vertices of φ at the *initial* pose.
* ``dilated`` = c dilated by 4 frames each side (binary dilation in time).
* ``valid`` = d0 ≥ −0.15 m (deeper frames are skipped by every per-hand term: the initial pose is
  too wrong there for local arm offsets, and the SDF of a deep point says little).
* ``contact`` = dilated ∧ valid ∧ d0 ≤ τ_close (0.12 m): frames where the simulator says the hand
  touches and the retargeted hand is close enough to be put on the surface by the arm alone.
* ``strict`` = contact ∧ d0 ≤ τ_strict (0.02 m): already touching (reported, and the target band
  of E_close).

Terms (each a mean over its active (t, h) entries, 0 when none is active):
* ``E_surf``  = Σ_v w_v φ_v² / Σ_v w_v over palm vertices, w_v = exp(−|φ_v|/0.01) (weights
  detached): snaps the palm vertices that are already near the surface onto it. [contact]
* ``E_close`` = relu(φ(p) − τ_strict)²: pulls a hand that is within τ_close but not within τ_strict
  until p is within τ_strict. p = the hand joint 22/23 (``close_point="hand_joint"``, default: the
  point the 0.05 m contact rule of docs/paper.md#contact-metrics reads) or the nearest hand vertex (``"nearest_vertex"``, the
  literal reading; with anny's curled fingers it leaves the hand joint ~6 cm off). [contact]
  With ``close_joint_max`` set (hand-thickness band, ``close_point="hand_joint"``) the joint's band is
  b = min(τ_strict + (φ_joint − φ_nearest)⁻, close_joint_max): the pull stops once the nearest hand vertex is
  within τ_strict, so a hand whose fingers reach below the joint is not pushed into the object, but never
  before the joint is within close_joint_max (under the 0.05 m rule of docs/paper.md#contact-metrics).
* ``E_slip``  = ‖p_{t+1} − p_t‖² of the hand joint (22/23) in the object frame, for pairs with
  contact at t and t+1: no sliding over the surface during a grasp.
* ``E_palm``  = 1 − ⟨n_palm, −∇φ̂⟩: n_palm = palm-vertex centroid minus hand-vertex centroid with
  its component along the wrist→hand axis removed, normalised; ∇φ̂ = normalised SDF gradient (central
  differences, 1 mm, detached) at the palm centroid: the palm faces the surface. [contact]
  With ``palm_wrist_only`` (default) its gradient reaches only the wrist offsets (value unchanged:
  n is rewritten as G_elbow⁻ L_wrist G_wrist⁻ᵀ n⁻ with ⁻ = detached), so turning the palm never
  swings the upper arm off the surface (with all joints free this O(1) term outweighed
  the O(cm²) distance terms in Adam's step and recall dropped).
* ``E_plane`` = variance over palm vertices of φ: the palm lies flat on the surface. [contact]
* ``E_orient``= ‖R^obj_{t+1} − R^obj_t‖_F² of the wrist's global rotation in the object frame
  (Rᵀ_obj R_wrist), for contact pairs: the grasp orientation is rigid while holding.
* ``E_cont``  = 3 E_surf + 1 E_close + 1 E_slip + 0.5 E_palm + 1 E_plane + 0.5 E_orient.
* ``E_hand``  = mean over hand vertices of min(relu(−φ), 0.10)² [valid]: penetration, depth clamped.
* ``E_body``  = mean of relu(−φ)² over the 2,000 non-hand vertices per frame nearest to the object
  at the initial pose (only arm vertices move, the rest is constant).
* ``E_clear`` = mean relu(0.02 − φ)² at points p = e + s (w − e), s = 0, 1/4, 2/4, 3/4 on the
  elbow→wrist segment: the forearm keeps clear of the object.
* ``E_pen``   = 8 E_hand + 3 E_body + 1 E_clear.
* ``E_sm``    = mean_t Σ_j ‖Δθ_{t+1} − 2Δθ_t + Δθ_{t−1}‖² (weight 3); ``E_reg`` = mean_t Σ_j ‖Δθ_t‖²
  (weight 0.1).
Phase 1 (200 iterations): E_pen + 3 E_sm + 0.1 E_reg. Phase 2 (400): + E_cont. Adam, lr 5e-3.

Speed (same values and gradients as the definitions above; tests/retarget/test_retarget_fast_refine.py):
only the two arm chains are re-posed (:mod:`padhoi.retarget.arm_pose`), only hand vertices and the
body-term vertices are skinned (LBS folded into one matrix product; body vertices no arm drives are
constant and summed once), and during the iterations φ is skipped where a Lipschitz bound proves it
positive (far hands on frames without contact terms, body vertices that have not moved close).
``benchmarks/bench_retarget.py --anny``: ~15× fewer seconds per iteration than full skinning.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from padhoi.body.constants import L_HAND, L_WRIST, R_HAND, R_WRIST
from padhoi.retarget.arm_pose import REFINED_JOINTS, ArmPoser
from padhoi.retarget.body_utils import BodyModelLike, hand_vertex_ids
from padhoi.retarget.configuration_retarget import RefineConfig

TorchSDF = Callable[[torch.Tensor], torch.Tensor]
SDF_SLOPE_BOUND = 3.0**0.5  # |∇φ| ≤ √3 for trilinear interpolation of a 1-Lipschitz grid; 1 for exact SDFs
L_ELBOW, R_ELBOW = 18, 19


# --------------------------------------------------------------------------- SDF in world
def sdf_world(
    sdf: TorchSDF, points: torch.Tensor, obj_trans: torch.Tensor, obj_rot: torch.Tensor
) -> torch.Tensor:
    """φ ``(T, N)`` of world points ``(T, N, 3)`` for the object posed ``obj_trans (T,3)``, ``obj_rot (T,3,3)``."""
    local = torch.einsum("tni,tij->tnj", points - obj_trans[:, None], obj_rot)  # Rᵀ (p − t)
    return sdf(local)


def sdf_gradient_world(
    sdf: TorchSDF, points: torch.Tensor, obj_trans: torch.Tensor, obj_rot: torch.Tensor, eps: float = 1e-3
) -> torch.Tensor:
    """Normalised ∇φ ``(T, N, 3)`` in world (central differences of step ``eps`` m, no autograd)."""
    with torch.no_grad():
        local = torch.einsum("tni,tij->tnj", points - obj_trans[:, None], obj_rot)
        e = torch.eye(3, dtype=points.dtype) * eps
        g = torch.stack([(sdf(local + e[i]) - sdf(local - e[i])) / (2 * eps) for i in range(3)], -1)
        g = torch.einsum("tij,tnj->tni", obj_rot, g)
        return g / g.norm(dim=-1, keepdim=True).clamp_min(1e-9)


# --------------------------------------------------------------------------- masks
def dilate_mask(mask: np.ndarray | torch.Tensor, frames: int) -> torch.Tensor:
    """Binary dilation in time of ``(T, ...)`` bool by ``frames`` each side."""
    m = torch.as_tensor(np.asarray(mask), dtype=torch.bool)
    if frames <= 0:
        return m.clone()
    out = m.clone()
    for s in range(1, frames + 1):
        out[s:] |= m[:-s]
        out[:-s] |= m[s:]
    return out


def contact_masks(
    initial_hand_sdf: torch.Tensor, sim_contacts: np.ndarray | torch.Tensor, config: RefineConfig
) -> dict[str, torch.Tensor]:
    """Masks ``(T, 2)`` bool ``{"dilated", "valid", "contact", "strict"}`` (definitions in the module docstring)."""
    d0 = torch.as_tensor(initial_hand_sdf)
    c = torch.as_tensor(np.asarray(sim_contacts), dtype=torch.bool)
    if c.shape != d0.shape or c.ndim != 2 or c.shape[1] != 2:
        raise ValueError(
            f"sim contacts must be (T, 2) [left, right] like the hand SDF {tuple(d0.shape)}; got {tuple(c.shape)}"
        )
    dilated = dilate_mask(c, config.dilate_frames)
    valid = d0 >= config.skip_below
    contact = dilated & valid & (d0 <= config.close_tau)
    strict = contact & (d0 <= config.strict_tau)
    return {"dilated": dilated, "valid": valid, "contact": contact, "strict": strict}


def _masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    m = mask.to(values.dtype)
    n = m.sum()
    return (values * m).sum() / n if n > 0 else values.sum() * 0.0


# --------------------------------------------------------------------------- energy terms
def e_surf(phi_palm: torch.Tensor, mask: torch.Tensor, weight_scale: float) -> torch.Tensor:
    """``phi_palm (T,2,P)`` → weighted mean of φ² with w = exp(−|φ|/scale) (detached), over ``mask (T,2)``."""
    w = torch.exp(-phi_palm.detach().abs() / weight_scale)
    per = (w * phi_palm**2).sum(-1) / w.sum(-1).clamp_min(1e-12)
    return _masked_mean(per, mask)


def e_close(phi_hand: torch.Tensor, mask: torch.Tensor, strict_tau: float) -> torch.Tensor:
    """relu(min_v φ − τ_strict)² over ``mask``; ``phi_hand (T,2,V)``."""
    return _masked_mean(torch.relu(phi_hand.min(-1).values - strict_tau) ** 2, mask)


def e_close_band(
    phi_joint: torch.Tensor,
    phi_nearest: torch.Tensor,
    mask: torch.Tensor,
    strict_tau: float,
    joint_max: float,
) -> torch.Tensor:
    """relu(φ_j − b)² over ``mask`` with the hand-thickness band b = min(τ_strict + (φ_j − φ_nearest), joint_max), the
    depth φ_j − φ_nearest detached; ``phi_joint``/``phi_nearest`` ``(T,2)``. Zero once the nearest vertex is within
    τ_strict (b ≥ φ_j) or the joint is within ``joint_max``."""
    band = (strict_tau + (phi_joint - phi_nearest).detach()).clamp(max=joint_max)
    return _masked_mean(torch.relu(phi_joint - band) ** 2, mask)


def _pair_mask(mask: torch.Tensor) -> torch.Tensor:
    return mask[1:] & mask[:-1]


def e_slip(hand_in_object: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """‖p_{t+1} − p_t‖² of hand points ``(T,2,3)`` in the object frame over consecutive contact frames."""
    step = ((hand_in_object[1:] - hand_in_object[:-1]) ** 2).sum(-1)
    return _masked_mean(step, _pair_mask(mask))


def palm_directions(
    palm_vertices: torch.Tensor, hand_vertices: torch.Tensor, wrist: torch.Tensor, hand_joint: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Palm normal ``(T,2,3)`` (unit) and palm centroid ``(T,2,3)`` from vertices ``(T,2,P|V,3)`` and joints ``(T,2,3)``."""
    palm_c = palm_vertices.mean(-2)
    v = palm_c - hand_vertices.mean(-2)
    axis = hand_joint - wrist
    axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    v = v - (v * axis).sum(-1, keepdim=True) * axis
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-9), palm_c


def e_palm(palm_normal: torch.Tensor, sdf_grad: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """1 − ⟨n_palm, −∇φ̂⟩ over ``mask``; both ``(T,2,3)`` unit vectors (world)."""
    return _masked_mean(1.0 + (palm_normal * sdf_grad).sum(-1), mask)


def e_plane(phi_palm: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Variance over palm vertices of φ ``(T,2,P)``, over ``mask``."""
    return _masked_mean(phi_palm.var(-1, unbiased=False), mask)


def e_orient(wrist_rot_in_object: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """‖R_{t+1} − R_t‖_F² of wrist rotations ``(T,2,3,3)`` in the object frame over contact pairs."""
    d = ((wrist_rot_in_object[1:] - wrist_rot_in_object[:-1]) ** 2).sum((-1, -2))
    return _masked_mean(d, _pair_mask(mask))


def e_hand_pen(phi_hand: torch.Tensor, valid: torch.Tensor, clamp: float) -> torch.Tensor:
    """Mean over hand vertices ``(T,2,V)`` of min(relu(−φ), clamp)², over ``valid (T,2)``."""
    return _masked_mean((torch.relu(-phi_hand).clamp(max=clamp) ** 2).mean(-1), valid)


def e_body_pen(phi_body: torch.Tensor) -> torch.Tensor:
    """Mean of relu(−φ)² over body vertices ``(T,N)``."""
    return (torch.relu(-phi_body) ** 2).mean()


def e_clearance(phi_segment: torch.Tensor, clearance: float) -> torch.Tensor:
    """Mean relu(clearance − φ)² at elbow→wrist segment points ``(T,2,S)``."""
    return (torch.relu(clearance - phi_segment) ** 2).mean()


def e_smooth(delta: torch.Tensor) -> torch.Tensor:
    """mean_t Σ ‖Δ_{t+1} − 2Δ_t + Δ_{t−1}‖² of offsets ``(T, J, 3)`` (0 for T < 3)."""
    if delta.shape[0] < 3:
        return delta.sum() * 0.0
    return ((delta[2:] - 2 * delta[1:-1] + delta[:-2]) ** 2).sum((-1, -2)).mean()


def e_reg(delta: torch.Tensor) -> torch.Tensor:
    """mean_t Σ ‖Δ_t‖² of offsets ``(T, J, 3)``."""
    return (delta**2).sum((-1, -2)).mean()


# --------------------------------------------------------------------------- optimisation
@dataclass
class RefineResult:
    """Refined local rotations ``(T,21,3,3)``, joints ``(T,24,3)``, offsets ``(T,8,3)`` and figures."""

    local_rot: torch.Tensor
    joints: torch.Tensor
    delta: torch.Tensor
    masks: dict[str, torch.Tensor]
    figures: dict[str, float] = field(default_factory=dict)
    energy_curve: list[dict[str, float]] = field(default_factory=list)


class _Evaluator:
    """Computes every term for a given Δθ (shared by the optimisation loop and the figures).

    Speed: the arms are re-posed by :class:`ArmPoser` (only the two 4-joint chains, both sides at
    once) and only the vertices the terms read are skinned — the hand vertices (palms are a subset)
    and, for ``E_body``, the per-frame nearest body vertices chosen at the initial pose. Of those,
    vertices that no refined joint drives (torso, head, legs) are constant, so their part of
    ``E_body`` is computed once; the term's value is unchanged (same vertices, same mean).
    """

    def __init__(self, body, pelvis, root_rot, local_rot, betas, obj_trans, obj_rot, sdf, config):
        self.body, self.pelvis, self.root_rot, self.local0, self.betas = (
            body,
            pelvis,
            root_rot,
            local_rot,
            betas,
        )
        self.obj_trans, self.obj_rot, self.sdf, self.cfg = obj_trans, obj_rot, sdf, config
        self.poser = ArmPoser(body, pelvis, root_rot, local_rot, betas)
        ids = hand_vertex_ids(body)
        self.ids = ids
        # skinned hand subset ordered [left palm, rest of left hand, right palm, rest of right hand]; split with
        # torch.split + cat (cheap in backward; slicing/fancy indexing scatter into full-size zeros)
        order = []
        for side in ("left", "right"):
            hand, palm = ids[f"{side}_hand"], ids[f"{side}_palm"]
            if not bool(torch.isin(palm, hand).all()):
                raise ValueError(
                    f"body vertex set {side}_palm is not inside {side}_hand; the body layer's vertex sets are inconsistent"
                )
            order += [palm, hand[~torch.isin(hand, palm)]]
        self.split_sizes = [int(o.numel()) for o in order]
        self.hand_subset = self.poser.subset(torch.cat(order))
        self._body_ready = False
        s = torch.arange(config.clearance_samples, dtype=pelvis.dtype) / config.clearance_samples
        self.seg_s = s

    def _prepare_body_term(self) -> None:
        """Pick, per frame, the ``body_vertices`` non-hand vertices nearest the object at the initial pose;
        split them into constant ones (summed once) and arm-driven ones (skinned every iteration)."""
        cfg, T = self.cfg, self.pelvis.shape[0]
        with torch.no_grad():
            verts = self.body.skin(
                self.poser.root_trans, self.root_rot, self.local0, self.betas
            )  # (T,V,3), once
            keep = torch.ones(verts.shape[1], dtype=torch.bool)
            keep[torch.cat([self.ids["left_hand"], self.ids["right_hand"]])] = False
            cand = torch.nonzero(keep).squeeze(1)
            phi_all = self.phi(verts[:, cand])
            k = min(cfg.body_vertices, cand.numel())
            near = phi_all.topk(k, dim=1, largest=False)
            body_ids = cand[near.indices]  # (T, k)
            if self.poser.has_correctives:
                moving = torch.ones_like(body_ids, dtype=torch.bool)
            else:
                moving = self.poser.weights[:, self.poser.arm_cols].sum(-1)[body_ids] > 0
            self.body_count = T * k
            self.body_static = (torch.relu(-near.values[~moving]) ** 2).sum()
            n_mov = moving.sum(1)
            width = max(int(n_mov.max()), 1)
            order = torch.argsort((~moving).to(torch.int8), dim=1, stable=True)[
                :, :width
            ]  # moving entries first
            self.body_mask = torch.arange(width)[None] < n_mov[:, None]  # (T, width)
            chosen = torch.gather(body_ids, 1, order)
            self.body_subset = self.poser.subset(chosen)
            self.body_pts0 = torch.gather(
                verts, 1, chosen[..., None].expand(-1, -1, 3)
            )  # (T, width, 3) initial positions
            self.body_phi0 = torch.gather(near.values, 1, order)  # their initial φ
        self._body_ready = True

    def phi(self, pts: torch.Tensor) -> torch.Tensor:
        t = pts.shape[0]
        flat = pts.reshape(t, -1, 3)
        return sdf_world(self.sdf, flat, self.obj_trans, self.obj_rot).reshape(pts.shape[:-1])

    def pose(self, delta: torch.Tensor) -> torch.Tensor:
        return self.poser.pose(delta).local

    def _hand_phi(self, side_verts: torch.Tensor, contact: torch.Tensor | None) -> torch.Tensor:
        """φ ``(T, H)`` of one hand's vertices ``(T, H, 3)``. With ``contact (T,)`` given (optimisation
        iterations), frames where the hand provably cannot touch the object and no contact term is active
        get the lower bound φ(c) − L·r (> 0) instead of per-vertex values: every term is then exactly what
        per-vertex φ gives (E_hand's relu(−φ) is 0 for both, contact terms are masked out), and only the
        SDF evaluations of far-away hands are skipped. c = vertex centroid, r = max vertex distance from c,
        L = √3 bounds the slope of a trilinearly interpolated grid SDF (1 for exact SDFs)."""
        if contact is None:
            return self.phi(side_verts)
        with torch.no_grad():
            centre = side_verts.mean(1, keepdim=True)
            radius = ((side_verts - centre) ** 2).sum(-1).max(1).values.sqrt()
            bound = self.phi(centre)[:, 0] - SDF_SLOPE_BOUND * radius
            near = (bound <= 0) | contact
            idx = torch.nonzero(near).squeeze(1)
        if idx.numel() == near.numel():
            return self.phi(side_verts)
        phi = bound[:, None].expand(side_verts.shape[:2])
        if idx.numel() == 0:
            return phi
        near_phi = sdf_world(self.sdf, side_verts[idx], self.obj_trans[idx], self.obj_rot[idx])
        return phi.index_copy(0, idx, near_phi)

    def __call__(
        self,
        delta: torch.Tensor,
        masks: dict[str, torch.Tensor] | None,
        contact_terms: bool,
        cull: bool = False,
    ) -> dict[str, torch.Tensor]:
        """Energy terms at ``delta``. ``cull`` (iterations only): skip SDF evaluations of hands far from the
        object (exact for every energy term; ``hand_min_sdf`` is then a lower bound on far frames)."""
        pose = self.poser.pose(delta)
        joints, grot = pose.joints, pose.global_rot
        hand_verts = self.poser.skin(pose, self.hand_subset)  # (T, V_l + V_r, 3), order [lp, lo, rp, ro]
        n_l = self.split_sizes[0] + self.split_sizes[1]
        lh, rh = torch.split(hand_verts, [n_l, hand_verts.shape[1] - n_l], 1)
        gate = masks["contact"] if (cull and masks is not None) else None
        phi_lh = self._hand_phi(lh, None if gate is None else gate[:, 0])
        phi_rh = self._hand_phi(rh, None if gate is None else gate[:, 1])
        lp, _ = torch.split(lh, self.split_sizes[:2], 1)
        rp, _ = torch.split(rh, self.split_sizes[2:], 1)
        phi_lp, _ = torch.split(phi_lh, self.split_sizes[:2], 1)
        phi_rp, _ = torch.split(phi_rh, self.split_sizes[2:], 1)
        out: dict[str, torch.Tensor] = {"joints": joints, "local": pose.local}
        hand_min = torch.stack([phi_lh.min(-1).values, phi_rh.min(-1).values], -1)
        out["hand_min_sdf"] = hand_min
        out["pen_depth_mean"] = torch.cat([torch.relu(-phi_lh), torch.relu(-phi_rh)], -1).mean()
        if masks is None:
            return out
        cfg = self.cfg
        valid, contact = masks["valid"], masks["contact"]
        e_h = 0.5 * (
            e_hand_pen(phi_lh[:, None], valid[:, :1], cfg.hand_pen_clamp)
            + e_hand_pen(phi_rh[:, None], valid[:, 1:], cfg.hand_pen_clamp)
        )
        if not self._body_ready:
            self._prepare_body_term()
        body_pts = self.poser.skin(pose, self.body_subset)
        if cull:  # φ(p) ≥ φ(p0) − L·|p − p0| > 0 ⇒ relu(−φ) = 0: evaluate φ only where it may be ≤ 0 (exact)
            with torch.no_grad():
                moved = ((body_pts - self.body_pts0) ** 2).sum(-1).sqrt()
                t_idx, k_idx = torch.nonzero(
                    self.body_mask & (self.body_phi0 - SDF_SLOPE_BOUND * moved <= 0), as_tuple=True
                )
            local = torch.einsum(
                "ni,nij->nj", body_pts[t_idx, k_idx] - self.obj_trans[t_idx], self.obj_rot[t_idx]
            )
            moving_sum = (torch.relu(-self.sdf(local)) ** 2).sum()
        else:
            phi_body = self.phi(body_pts)
            moving_sum = ((torch.relu(-phi_body) ** 2) * self.body_mask).sum()
        e_b = (
            moving_sum + self.body_static
        ) / self.body_count  # = e_body_pen over the (T, k) chosen vertices
        elbows, wrists = joints[:, [L_ELBOW, R_ELBOW]], joints[:, [L_WRIST, R_WRIST]]
        seg = elbows[:, :, None] + self.seg_s[None, None, :, None] * (wrists - elbows)[:, :, None]
        e_c = e_clearance(self.phi(seg), cfg.clearance)
        out.update(hand=e_h, body=e_b, clear=e_c, smooth=e_smooth(delta), reg=e_reg(delta))
        total = (
            cfg.w_hand_pen * e_h
            + cfg.w_body_pen * e_b
            + cfg.w_clearance * e_c
            + cfg.w_smooth * out["smooth"]
            + cfg.w_reg * out["reg"]
        )
        if contact_terms:
            cl, cr = contact[:, :1], contact[:, 1:]
            surf = 0.5 * (
                e_surf(phi_lp[:, None], cl, cfg.weight_scale) + e_surf(phi_rp[:, None], cr, cfg.weight_scale)
            )
            if cfg.close_point == "hand_joint":
                phi_j = self.phi(joints[:, [L_HAND, R_HAND]][:, :, None])  # (T,2,1)
                if cfg.close_joint_max is None:
                    close = 0.5 * (
                        e_close(phi_j[:, :1], cl, cfg.strict_tau) + e_close(phi_j[:, 1:], cr, cfg.strict_tau)
                    )
                else:
                    near = torch.stack([phi_lh.min(-1).values, phi_rh.min(-1).values], -1)  # (T,2)
                    close = 0.5 * sum(
                        e_close_band(
                            phi_j[:, h, 0, None],
                            near[:, h, None],
                            contact[:, h, None],
                            cfg.strict_tau,
                            cfg.close_joint_max,
                        )
                        for h in (0, 1)
                    )
            else:
                close = 0.5 * (
                    e_close(phi_lh[:, None], cl, cfg.strict_tau)
                    + e_close(phi_rh[:, None], cr, cfg.strict_tau)
                )
            plane = 0.5 * (e_plane(phi_lp[:, None], cl) + e_plane(phi_rp[:, None], cr))
            hands = joints[:, [L_HAND, R_HAND]]
            hands_obj = torch.einsum("tni,tij->tnj", hands - self.obj_trans[:, None], self.obj_rot)
            slip = e_slip(hands_obj, contact)
            n_l, c_l = palm_directions(lp[:, None], lh[:, None], wrists[:, :1], hands[:, :1])
            n_r, c_r = palm_directions(rp[:, None], rh[:, None], wrists[:, 1:], hands[:, 1:])
            normals, centres = torch.cat([n_l, n_r], 1), torch.cat([c_l, c_r], 1)
            if cfg.palm_wrist_only:  # same value, gradient only through the wrist's local rotation
                g_par, g_wr = grot[:, [L_ELBOW, R_ELBOW]].detach(), grot[:, [L_WRIST, R_WRIST]].detach()
                l_wr = pose.local[:, [L_WRIST - 1, R_WRIST - 1]]
                n_wrist = g_wr.transpose(-1, -2) @ normals.detach()[..., None]  # (T,2,3,1) in the wrist frame
                normals = (g_par @ l_wr @ n_wrist)[..., 0]
            grad = sdf_gradient_world(self.sdf, centres.detach(), self.obj_trans, self.obj_rot)
            palm = e_palm(normals, grad, contact)
            wrist_obj = self.obj_rot[:, None].transpose(-1, -2) @ grot[:, [L_WRIST, R_WRIST]]
            orient = e_orient(wrist_obj, contact)
            e_cont = (
                cfg.w_surf * surf
                + cfg.w_close * close
                + cfg.w_slip * slip
                + cfg.w_palm * palm
                + cfg.w_plane * plane
                + cfg.w_orient * orient
            )
            out.update(surf=surf, close=close, slip=slip, palm=palm, plane=plane, orient=orient, cont=e_cont)
            total = total + e_cont
        out["total"] = total
        return out


def refine_motion(
    body: BodyModelLike,
    pelvis: torch.Tensor,
    root_rot: torch.Tensor,
    local_rot: torch.Tensor,
    betas: torch.Tensor,
    obj_trans: torch.Tensor,
    obj_rot: torch.Tensor,
    sdf: TorchSDF,
    sim_contacts: np.ndarray | torch.Tensor,
    config: RefineConfig,
    progress=None,
) -> RefineResult:
    """Refine arm rotations of one episode.

    ``pelvis (T,3)`` world pelvis joint, ``root_rot (T,3,3)``, ``local_rot (T,21,3,3)``, ``betas``;
    object ``obj_trans (T,3)``, ``obj_rot (T,3,3)`` and its object-frame torch SDF; ``sim_contacts
    (T,2)`` bool [left, right]. Returns :class:`RefineResult` with before/after figures.
    """
    t0 = time.perf_counter()
    f = torch.float32
    pelvis, root_rot, local_rot = pelvis.to(f), root_rot.to(f), local_rot.to(f)
    obj_trans, obj_rot, betas = obj_trans.to(f), obj_rot.to(f), betas.to(f)
    ev = _Evaluator(body, pelvis, root_rot, local_rot, betas, obj_trans, obj_rot, sdf, config)
    delta = torch.zeros(pelvis.shape[0], len(REFINED_JOINTS), 3, dtype=f, requires_grad=True)
    with torch.no_grad():
        init = ev(delta, None, False)
    masks = contact_masks(init["hand_min_sdf"], sim_contacts, config)
    opt = torch.optim.Adam([delta], lr=config.lr)
    n_total = config.iters_no_contact + config.iters_contact
    curve: list[dict[str, float]] = []
    for it in range(n_total):
        contact_terms = it >= config.iters_no_contact
        terms = ev(delta, masks, contact_terms, cull=True)
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        opt.step()
        if it % 25 == 0 or it == n_total - 1:
            curve.append({"iter": it, **{k: float(v.detach()) for k, v in terms.items() if v.ndim == 0}})
            if progress is not None:
                progress((it + 1) / max(n_total, 1), f"refine iter {it} E={float(terms['total']):.4g}")
    with torch.no_grad():
        final = ev(delta, masks, True)
        before = ev(torch.zeros_like(delta), masks, True)
    figures = {
        "frames": int(pelvis.shape[0]),
        "contact_frames": int(masks["contact"].any(-1).sum()),
        "skipped_hand_frames": int((~masks["valid"]).sum()),
        "strict_frames_before": int(masks["strict"].any(-1).sum()),
        "strict_frames_after": int(
            ((final["hand_min_sdf"] <= config.strict_tau) & masks["contact"]).any(-1).sum()
        ),
        "hand_pen_depth_mean_m_before": float(init["pen_depth_mean"]),
        "hand_pen_depth_mean_m_after": float(final["pen_depth_mean"]),
        "energy_before": float(before["total"]),
        "energy_after": float(final["total"]),
        "delta_max_rad": float(delta.detach().norm(dim=-1).max()) if delta.numel() else 0.0,
        "seconds": time.perf_counter() - t0,
    }
    return RefineResult(
        final["local"].detach(), final["joints"].detach(), delta.detach(), masks, figures, curve
    )
