"""The fast refinement path (arm-chain FK, subset skinning, SDF culling) equals the definitions
computed the slow way: full ``BodyModel.forward``/``skin`` of every vertex and φ of every point."""

import copy

import numpy as np
import pytest
import torch
from retarget_fixtures import synthetic_motion

from padhoi.geometry.rotations import axis_angle_to_matrix
from padhoi.objects.sdf import BoxUnionSDF
from padhoi.retarget import refine as R
from padhoi.retarget.arm_pose import REFINED_JOINTS, ArmPoser
from padhoi.retarget.body_utils import hand_vertex_ids, pelvis_rest_offset
from padhoi.retarget.configuration_retarget import RefineConfig

T = 12


def _no_correctives(body):
    """Same body without pose correctives (the anny case): the static/moving skinning split is used."""
    b = copy.copy(body)
    b._pose_correctives = lambda local_rot: None
    return b


def _scene(body):
    """Object = 3 boxes posed with the left hand: one the left hand sinks ~1 cm into (contact frames), one
    holding the right wrist but not the right hand's centroid (the culling bound must use the hand's radius),
    one through the torso (constant body vertices inside)."""
    pelvis, root, local = (torch.as_tensor(x, dtype=torch.float32) for x in synthetic_motion(T, 2))
    betas = torch.zeros(body.num_betas)
    poser = ArmPoser(body, pelvis, root, local, betas)
    obj_t = (poser.joints0[:, 22] + torch.tensor([0.0, 0.0, -0.19])).clone()
    obj_r = axis_angle_to_matrix(torch.tensor([0.0, 0.0, 0.3])).expand(T, 3, 3).clone()
    to_obj = lambda p: (obj_r[0].T @ (p - obj_t[0])).numpy()  # noqa: E731
    j0 = poser.joints0[0]
    centers = np.stack([np.zeros(3), to_obj(j0[21] + 0.3 * (j0[19] - j0[21])), to_obj(j0[3])])
    half = np.array([[0.2, 0.2, 0.2], [0.09, 0.09, 0.09], [0.06, 0.06, 0.06]])
    sdf = BoxUnionSDF(centers, half, np.repeat(np.eye(3)[None], 3, 0))
    return pelvis, root, local, betas, obj_t, obj_r, sdf


def _reference_terms(body, pelvis, root, local, betas, delta, obj_t, obj_r, sdf, masks, cfg, body_ids):
    """The energy terms straight from the definitions (module docstring of padhoi.retarget.refine)."""
    full = local.clone()
    idx = torch.tensor(REFINED_JOINTS) - 1
    full[:, idx] = local[:, idx] @ axis_angle_to_matrix(delta)
    trans = pelvis - pelvis_rest_offset(body, betas)
    out = body.forward(trans, root, full, betas)
    verts = body.skin(trans, root, full, betas)
    ids = hand_vertex_ids(body)
    phi = lambda p: R.sdf_world(sdf, p, obj_t, obj_r)  # noqa: E731
    lh, rh, lp, rp = (verts[:, ids[k]] for k in ("left_hand", "right_hand", "left_palm", "right_palm"))
    pl, pr, ppl, ppr = phi(lh), phi(rh), phi(lp), phi(rp)
    v, c = masks["valid"], masks["contact"]
    hand = 0.5 * (
        R.e_hand_pen(pl[:, None], v[:, :1], cfg.hand_pen_clamp)
        + R.e_hand_pen(pr[:, None], v[:, 1:], cfg.hand_pen_clamp)
    )
    body_pts = torch.gather(verts, 1, body_ids[..., None].expand(-1, -1, 3))
    surf = 0.5 * (
        R.e_surf(ppl[:, None], c[:, :1], cfg.weight_scale)
        + R.e_surf(ppr[:, None], c[:, 1:], cfg.weight_scale)
    )
    if cfg.close_point == "hand_joint":  # φ of the hand joints 22/23
        pj = phi(out.joints[:, [22, 23]])[..., None]  # (T,2,1)
        close = 0.5 * (
            R.e_close(pj[:, :1], c[:, :1], cfg.strict_tau) + R.e_close(pj[:, 1:], c[:, 1:], cfg.strict_tau)
        )
    else:
        close = 0.5 * (
            R.e_close(pl[:, None], c[:, :1], cfg.strict_tau)
            + R.e_close(pr[:, None], c[:, 1:], cfg.strict_tau)
        )
    plane = 0.5 * (R.e_plane(ppl[:, None], c[:, :1]) + R.e_plane(ppr[:, None], c[:, 1:]))
    return {
        "hand": hand,
        "body": R.e_body_pen(phi(body_pts)),
        "surf": surf,
        "close": close,
        "plane": plane,
        "joints": out.joints,
        "verts": verts,
        "hand_min": torch.stack([pl.min(-1).values, pr.min(-1).values], -1),
    }


@pytest.mark.parametrize("correctives", [True, False])
def test_arm_poser_matches_body_model(tiny_body, correctives):
    body = tiny_body if correctives else _no_correctives(tiny_body)
    pelvis, root, local, betas, _, _, _ = _scene(body)
    poser = ArmPoser(body, pelvis, root, local, betas)
    assert poser.has_correctives == correctives
    delta = 0.3 * torch.randn(T, 8, 3, generator=torch.Generator().manual_seed(0))
    pose = poser.pose(delta)
    full = local.clone()
    idx = torch.tensor(REFINED_JOINTS) - 1
    full[:, idx] = local[:, idx] @ axis_angle_to_matrix(delta)
    ref = body.forward(poser.root_trans, root, full, betas)
    assert torch.allclose(pose.local, full, atol=1e-6)
    assert torch.allclose(pose.joints, ref.joints, atol=1e-5)
    assert torch.allclose(pose.global_rot, ref.global_rot, atol=1e-5)
    verts = body.skin(poser.root_trans, root, full, betas)
    ids = torch.arange(0, body.num_vertices, 3)
    assert torch.allclose(poser.skin(pose, poser.subset(ids)), verts[:, ids], atol=1e-5)
    per_frame = torch.stack(
        [torch.randperm(body.num_vertices, generator=torch.Generator().manual_seed(t))[:50] for t in range(T)]
    )
    got = poser.skin(pose, poser.subset(per_frame))
    assert torch.allclose(got, torch.gather(verts, 1, per_frame[..., None].expand(-1, -1, 3)), atol=1e-5)


@pytest.mark.parametrize("correctives", [True, False])
def test_fast_energy_equals_definition(tiny_body, correctives):
    body = tiny_body if correctives else _no_correctives(tiny_body)
    pelvis, root, local, betas, obj_t, obj_r, box_sdf = _scene(body)
    cfg = RefineConfig(body_vertices=40)
    ev = R._Evaluator(body, pelvis, root, local, betas, obj_t, obj_r, box_sdf, cfg)
    zero = torch.zeros(T, 8, 3)
    with torch.no_grad():
        init = ev(zero, None, False)
    contacts = np.zeros((T, 2), bool)
    contacts[3:9, 0] = True
    masks = R.contact_masks(init["hand_min_sdf"], contacts, cfg)
    assert masks["contact"][:, 0].any() and not masks["contact"][:, 1].any()
    ev(zero, masks, True)  # picks the body-penetration vertices at the initial pose
    chosen = ev.body_subset.ids
    # per-frame ids of the definition: the moving ones ev skins plus the constant ones it summed once
    verts0 = body.skin(ev.poser.root_trans, root, local, betas)
    keep = torch.ones(body.num_vertices, dtype=torch.bool)
    keep[torch.cat([ev.ids["left_hand"], ev.ids["right_hand"]])] = False
    cand = torch.nonzero(keep).squeeze(1)
    body_ids = cand[
        R.sdf_world(box_sdf, verts0[:, cand], obj_t, obj_r).topk(40, dim=1, largest=False).indices
    ]
    assert all(set(chosen[t][ev.body_mask[t]].tolist()) <= set(body_ids[t].tolist()) for t in range(T))
    delta = (0.1 * torch.randn(T, 8, 3, generator=torch.Generator().manual_seed(1))).requires_grad_(True)
    ref = _reference_terms(
        body, pelvis, root, local, betas, delta, obj_t, obj_r, box_sdf, masks, cfg, body_ids
    )
    assert ref["hand"].item() > 0 and ref["surf"].item() > 0  # the case exercises penetration and contact
    assert (ref["hand_min"][:, 1] < 0).any()  # the right hand (no contact frames) penetrates too
    if not correctives:
        assert ev.body_static.item() > 0  # constant body vertices inside the torso box count
    grads = []
    for cull in (False, True):
        got = ev(delta, masks, True, cull=cull)
        for k in ("hand", "body", "surf", "close", "plane"):
            assert got[k].item() == pytest.approx(ref[k].item(), rel=1e-4, abs=1e-9), (k, cull)
        assert torch.allclose(got["joints"], ref["joints"], atol=1e-5)
        grads.append(torch.autograd.grad(got["total"], delta)[0])
    assert torch.allclose(grads[0], grads[1], atol=1e-6)  # culling changes no gradient
    ref_total = sum(
        w * ref[k]
        for k, w in (
            ("hand", cfg.w_hand_pen),
            ("body", cfg.w_body_pen),
            ("surf", cfg.w_surf),
            ("close", cfg.w_close),
            ("plane", cfg.w_plane),
        )
    )
    got = ev(delta, masks, True)
    own = sum(
        w * got[k]
        for k, w in (
            ("hand", cfg.w_hand_pen),
            ("body", cfg.w_body_pen),
            ("surf", cfg.w_surf),
            ("close", cfg.w_close),
            ("plane", cfg.w_plane),
        )
    )
    g_ref = torch.autograd.grad(ref_total, delta)[0]
    g_own = torch.autograd.grad(own, delta)[0]
    assert torch.allclose(g_ref, g_own, atol=1e-5)
    assert torch.allclose(
        ev(delta.detach(), None, False)["hand_min_sdf"], ref["hand_min"].detach(), atol=1e-6
    )
