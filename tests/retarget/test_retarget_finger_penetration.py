"""Issue 6 follow-up: a hand whose fingers reach below the hand joint must not be pushed into the object.

E_close with ``close_point="hand_joint"`` pulls the joint (what the 0.05 m rule of docs/paper.md#contact-metrics reads) into the strict band;
with fingers curled 3.5 cm below the joint that drives them ~1.5 cm into the box. The hand-thickness band
(``close_joint_max``) stops the pull once the nearest hand vertex touches, but not before the joint is in band.
"""

import numpy as np
import pytest
import torch
from retarget_fixtures import build_synthetic_smplh, palm_box_scene

from padhoi.body.constants import L_HAND
from padhoi.body.smplx_backend import SmplxBody
from padhoi.objects.sdf import BoxUnionSDF
from padhoi.retarget import refine as R
from padhoi.retarget.arm_pose import REFINED_JOINTS
from padhoi.retarget.body_utils import hand_vertex_ids
from padhoi.retarget.configuration_retarget import RefineConfig

T = 10
CURL = 0.02  # fingertips 1.5 + 2 = 3.5 cm below the hand joint
GAP = 0.05  # palm face 5 cm above the box top (fingertips 3 cm, hand joint 6.5 cm)


@pytest.fixture(scope="module")
def curled_body() -> SmplxBody:
    return SmplxBody(build_synthetic_smplh(finger_curl=CURL), "smplh")


def _scene(body):
    # under the whole hand (y 0.72..0.92), clear of the forearm (ends at y 0.70)
    return palm_box_scene(body, T, GAP, (0.06, 0.10, 0.08), 0.82)


def _refine(body, **overrides):
    pelvis, root, local, b, sdf, contacts = _scene(body)
    eye = torch.eye(3).expand(T, 3, 3).clone()
    cfg = RefineConfig(
        **{"iters_no_contact": 10, "iters_contact": 200, "lr": 1e-2, "body_vertices": 200, **overrides}
    )
    rr = R.refine_motion(body, pelvis, root, local, b, torch.zeros(T, 3), eye, sdf, contacts, cfg)
    ev = R._Evaluator(body, pelvis, root, local, b, torch.zeros(T, 3), eye, sdf, cfg)
    with torch.no_grad():
        lh = ev.poser.skin(ev.poser.pose(rr.delta), ev.poser.subset(hand_vertex_ids(body)["left_hand"]))
    phi_hand = sdf(lh.reshape(-1, 3)).reshape(T, -1).numpy()
    return sdf(rr.joints[:, L_HAND]).numpy(), phi_hand


def test_scene_fingers_are_the_nearest_points(curled_body):
    phi_joint, phi_hand = _refine(curled_body, iters_contact=0, iters_no_contact=0)
    assert phi_joint == pytest.approx(GAP + 0.015, abs=2e-3)
    assert phi_hand.min(1) == pytest.approx(GAP - CURL, abs=2e-3)


def test_thickness_band_keeps_fingers_out_and_joint_in_contact(curled_body):
    phi_joint, phi_hand = _refine(curled_body, close_joint_max=0.045)
    assert np.all(phi_joint < 0.05), phi_joint  # the 0.05 m rule counts every frame as contact
    assert np.all(phi_hand.min(1) > -0.005), phi_hand.min(1)  # no vertex deeper than 5 mm


def test_fixed_joint_band_pushes_fingers_in(curled_body):
    """Without the thickness band E_close pulls the joint into the 2 cm band and the weak, vertex-averaged E_hand only
    partly holds the fingers out (~5 mm deep here, ~3.6 cm on the anny hand); the band keeps them out."""
    phi_joint, phi_hand = _refine(curled_body)
    assert np.all(phi_joint < 0.05)
    assert np.median(phi_hand.min(1)) < -0.003, phi_hand.min(1)
    _, phi_hand_band = _refine(curled_body, close_joint_max=0.045)
    assert np.median(phi_hand_band.min(1)) > np.median(phi_hand.min(1)) + 0.003


def test_hand_penetration_gradient_reaches_the_whole_arm(curled_body):
    """E_hand reads the finger vertices, and its gradient reaches collar, shoulder, elbow and wrist offsets."""
    pelvis, root, local, b, _, contacts = _scene(curled_body)
    # box top 1 cm above the fingertips' bottom: only finger vertices are inside
    sdf = BoxUnionSDF(
        np.array([[0.0, 0.82, 0.435 - CURL + 0.01 - 0.08]]), np.array([[0.06, 0.10, 0.08]]), np.eye(3)[None]
    )
    cfg = RefineConfig(body_vertices=200)
    eye = torch.eye(3).expand(T, 3, 3).clone()
    ev = R._Evaluator(curled_body, pelvis, root, local, b, torch.zeros(T, 3), eye, sdf, cfg)
    delta = torch.zeros(T, len(REFINED_JOINTS), 3, requires_grad=True)
    with torch.no_grad():
        masks = R.contact_masks(ev(delta, None, False)["hand_min_sdf"], contacts, cfg)
    terms = ev(delta, masks, False, cull=True)
    assert float(terms["hand"].detach()) > 0
    terms["hand"].backward()
    left = [REFINED_JOINTS.index(j) for j in (13, 16, 18, 20)]
    right = [REFINED_JOINTS.index(j) for j in (14, 17, 19, 21)]
    assert bool((delta.grad[:, left].norm(dim=-1) > 0).all())
    assert delta.grad[:, right].abs().max() == 0.0


def test_band_formula():
    phi_j = torch.tensor([[0.08], [0.08], [0.03]])
    near = torch.tensor([[0.05], [0.01], [0.0]])
    mask = torch.ones(3, 1, dtype=torch.bool)
    # depth 3 cm: band min(0.02 + 0.03, 0.045) = 0.045; depth 7 cm: band 0.045; depth 3 cm, joint at 3 cm: 0
    got = [float(R.e_close_band(phi_j[i : i + 1], near[i : i + 1], mask[:1], 0.02, 0.045)) for i in range(3)]
    assert got == pytest.approx([0.035**2, 0.035**2, 0.0])
    flat = float(R.e_close_band(torch.tensor([[0.06]]), torch.tensor([[0.05]]), mask[:1], 0.02, 0.045))
    assert flat == pytest.approx(
        (0.06 - 0.03) ** 2
    )  # thin hand: pull until the nearest vertex is within 2 cm


def test_config_rejects_band_outside_gate():
    with pytest.raises(ValueError, match="close_joint_max"):
        RefineConfig(close_joint_max=0.2)
