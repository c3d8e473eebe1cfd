"""Issue 6: refinement must put hands on the surface on contact frames (raising contact recall), not push them off.

Pins the two causes found on the held-out OMOMO clip: (1) E_close measured at the nearest hand vertex lets
curled fingers satisfy the strict band while the hand joint (what the 0.05 m rule of docs/paper.md#contact-metrics reads) stays off;
(2) E_palm, O(1) against O(cm²) distance terms, swung whole arms to turn the palm.
"""

import numpy as np
import pytest
import torch
from retarget_fixtures import palm_box_scene

from padhoi.body.constants import L_HAND
from padhoi.retarget import refine as R
from padhoi.retarget.arm_pose import REFINED_JOINTS
from padhoi.retarget.body_utils import hand_vertex_ids
from padhoi.retarget.configuration_retarget import RefineConfig

T = 12
GAP = (
    0.05  # the left palm (bottom face of the hand box, z = 0.435 at root_trans 0) hangs 5 cm above the object
)


def _scene(body):
    """A small box 5 cm under the left palm; contact on every frame, left hand only."""
    return palm_box_scene(body, T, GAP, (0.06, 0.05, 0.08), 0.80)


def _run(body, **overrides):
    pelvis, root, local, b, sdf, contacts = _scene(body)
    cfg = RefineConfig(iters_no_contact=10, iters_contact=150, lr=1e-2, body_vertices=200, **overrides)
    rr = R.refine_motion(
        body,
        pelvis,
        root,
        local,
        b,
        torch.zeros(T, 3),
        torch.eye(3).expand(T, 3, 3).clone(),
        sdf,
        contacts,
        cfg,
    )
    ids = hand_vertex_ids(body)
    ev = R._Evaluator(
        body, pelvis, root, local, b, torch.zeros(T, 3), torch.eye(3).expand(T, 3, 3).clone(), sdf, cfg
    )
    with torch.no_grad():
        out = ev(rr.delta, None, False)
        lh = ev.poser.skin(ev.poser.pose(rr.delta), ev.poser.subset(ids["left_hand"]))
    phi_joint = sdf(rr.joints[:, L_HAND]).numpy()
    phi_hand = sdf(lh.reshape(-1, 3)).reshape(T, -1).numpy()
    return rr, phi_joint, phi_hand, out


def test_hand_5cm_off_box_lands_on_surface_without_penetrating(tiny_body):
    rr, phi_joint, phi_hand, _ = _run(tiny_body)
    assert rr.masks["contact"][:, 0].all() and not rr.masks["contact"][:, 1].any()
    # before: joint 6.5 cm, nearest vertex 5 cm from the box; after: the hand joint within 1 cm of the strict band
    assert np.all(phi_joint < 0.02 + 0.01), phi_joint
    assert np.all(phi_hand.min(1) > -0.01), phi_hand.min(1)  # no penetration beyond 1 cm
    assert float(np.maximum(-phi_hand, 0).mean()) < 1e-3
    assert np.all(phi_joint < 0.05)  # counted as contact by the 0.05 m rule on every frame


def test_close_reads_the_hand_joint(tiny_body):
    """E_close's target point: the hand joint (6.5 cm off here) by default, the nearest vertex (5 cm) when asked."""
    pelvis, root, local, b, sdf, contacts = _scene(tiny_body)
    zero = torch.zeros(T, len(REFINED_JOINTS), 3)
    got = {}
    for point in ("hand_joint", "nearest_vertex"):
        cfg = RefineConfig(body_vertices=200, close_point=point)
        ev = R._Evaluator(
            tiny_body,
            pelvis,
            root,
            local,
            b,
            torch.zeros(T, 3),
            torch.eye(3).expand(T, 3, 3).clone(),
            sdf,
            cfg,
        )
        with torch.no_grad():
            masks = R.contact_masks(ev(zero, None, False)["hand_min_sdf"], contacts, cfg)
            got[point] = float(ev(zero, masks, True)["close"])
    joint_gap = GAP + (0.45 - 0.435)  # hand joint sits 1.5 cm above the palm face
    # mean over the two hands' terms; the right hand has no contact frames (0)
    assert got["hand_joint"] == pytest.approx(0.5 * (joint_gap - 0.02) ** 2, rel=1e-3)
    assert got["nearest_vertex"] == pytest.approx(0.5 * (GAP - 0.02) ** 2, rel=1e-3)


def test_palm_term_only_turns_the_wrist(tiny_body):
    pelvis, root, local, b, sdf, contacts = _scene(tiny_body)
    torch.manual_seed(0)
    delta0 = 0.2 * torch.randn(T, len(REFINED_JOINTS), 3)
    vals, grads = {}, {}
    for wrist_only in (True, False):
        cfg = RefineConfig(body_vertices=200, palm_wrist_only=wrist_only)
        ev = R._Evaluator(
            tiny_body,
            pelvis,
            root,
            local,
            b,
            torch.zeros(T, 3),
            torch.eye(3).expand(T, 3, 3).clone(),
            sdf,
            cfg,
        )
        with torch.no_grad():
            masks = R.contact_masks(ev(torch.zeros_like(delta0), None, False)["hand_min_sdf"], contacts, cfg)
        delta = delta0.clone().requires_grad_(True)
        terms = ev(delta, masks, True)
        terms["palm"].backward()
        vals[wrist_only], grads[wrist_only] = float(terms["palm"]), delta.grad.clone()
    assert vals[True] == pytest.approx(vals[False], rel=1e-5)  # same value
    wrists = [REFINED_JOINTS.index(20), REFINED_JOINTS.index(21)]
    others = [i for i in range(len(REFINED_JOINTS)) if i not in wrists]
    assert grads[True][:, others].abs().max() == 0.0
    assert grads[True][:, wrists].abs().max() > 0.0
    assert grads[False][:, others].abs().max() > 0.0  # without the cut the upper arm moves to turn the palm
