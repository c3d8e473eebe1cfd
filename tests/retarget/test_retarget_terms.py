"""Each refinement term, the masks and the SDF use on cases with a known answer."""

import math

import numpy as np
import pytest
import torch

from padhoi.geometry.rotations import axis_angle_to_matrix
from padhoi.retarget import refine as R
from padhoi.retarget.configuration_retarget import RefineConfig


def full(shape, v):
    return torch.full(shape, float(v))


def test_e_surf_weighted_square():
    assert R.e_surf(full((3, 1, 5), 0.01), torch.ones(3, 1, dtype=torch.bool), 0.01).item() == pytest.approx(
        1e-4
    )
    assert R.e_surf(full((3, 1, 5), 0.01), torch.zeros(3, 1, dtype=torch.bool), 0.01).item() == 0.0
    # a far vertex gets almost no weight: mean is dominated by the near one
    phi = torch.tensor([[[0.0, 0.2]]])
    assert R.e_surf(phi, torch.ones(1, 1, dtype=torch.bool), 0.01).item() < 1e-9


def test_e_close_pulls_to_strict_band():
    phi = torch.tensor([[[0.05, 0.3]]])
    assert R.e_close(phi, torch.ones(1, 1, dtype=torch.bool), 0.02).item() == pytest.approx(0.03**2)
    assert R.e_close(torch.tensor([[[0.01]]]), torch.ones(1, 1, dtype=torch.bool), 0.02).item() == 0.0


def test_e_slip_static_vs_moving():
    m = torch.ones(4, 1, dtype=torch.bool)
    assert R.e_slip(torch.zeros(4, 1, 3), m).item() == 0.0
    p = torch.zeros(4, 1, 3)
    p[:, 0, 0] = torch.arange(4) * 0.01
    assert R.e_slip(p, m).item() == pytest.approx(1e-4)


def test_e_palm_facing():
    grad = torch.tensor([[[0.0, 0.0, 1.0]]])
    m = torch.ones(1, 1, dtype=torch.bool)
    assert R.e_palm(-grad, grad, m).item() == pytest.approx(0.0)
    assert R.e_palm(grad, grad, m).item() == pytest.approx(2.0)


def test_palm_directions_removes_axis_component():
    palm = torch.tensor([[[[0.1, 0.0, -0.02]]]])
    hand = torch.tensor([[[[0.0, 0.0, 0.0]]]])
    n, c = R.palm_directions(palm, hand, torch.zeros(1, 1, 3), torch.tensor([[[1.0, 0.0, 0.0]]]))
    assert torch.allclose(n, torch.tensor([[[0.0, 0.0, -1.0]]]), atol=1e-6)


def test_e_plane_variance():
    phi = torch.tensor([[[0.0, 0.02]]])
    assert R.e_plane(phi, torch.ones(1, 1, dtype=torch.bool)).item() == pytest.approx(1e-4)


def test_e_orient_rotation_change():
    theta = 0.3
    rots = torch.stack([torch.eye(3), axis_angle_to_matrix(torch.tensor([0.0, 0.0, theta]))])[:, None]
    assert R.e_orient(rots, torch.ones(2, 1, dtype=torch.bool)).item() == pytest.approx(
        4 * (1 - math.cos(theta)), rel=1e-5
    )


def test_penetration_terms():
    v = torch.ones(1, 1, dtype=torch.bool)
    assert R.e_hand_pen(full((1, 1, 3), -0.05), v, 0.1).item() == pytest.approx(0.0025)
    assert R.e_hand_pen(full((1, 1, 3), -0.3), v, 0.1).item() == pytest.approx(0.01)  # clamped
    assert R.e_hand_pen(full((1, 1, 3), 0.3), v, 0.1).item() == 0.0
    assert R.e_body_pen(torch.tensor([[-0.1, 0.5]])).item() == pytest.approx(0.005)
    assert R.e_clearance(torch.zeros(1, 2, 4), 0.02).item() == pytest.approx(4e-4)


def test_smoothness_and_regulariser():
    t = torch.arange(5.0)
    lin = (t[:, None, None] * torch.ones(5, 2, 3)).clone()
    assert R.e_smooth(lin).item() == pytest.approx(0.0, abs=1e-10)
    quad = (t[:, None, None] ** 2) * torch.ones(5, 1, 1)
    assert R.e_smooth(quad).item() == pytest.approx(4.0)
    assert R.e_reg(torch.full((3, 2, 3), 0.1)).item() == pytest.approx(0.06)


def test_masks_dilate_skip_close():
    cfg = RefineConfig()
    c = np.zeros((12, 2), bool)
    c[6, 0] = True
    d0 = torch.full((12, 2), 0.05)
    d0[3, 0] = -0.2  # deep inside: skipped
    d0[8, 0] = 0.5  # too far: no contact terms
    d0[5, 0] = 0.01  # touching: strict
    m = R.contact_masks(d0, c, cfg)
    assert m["dilated"][:, 0].nonzero().squeeze(1).tolist() == list(range(2, 11))
    assert not m["valid"][3, 0] and not m["contact"][3, 0]
    assert not m["contact"][8, 0] and m["contact"][7, 0]
    assert m["strict"][:, 0].nonzero().squeeze(1).tolist() == [5]
    assert not m["contact"][:, 1].any()
    with pytest.raises(ValueError, match="sim contacts"):
        R.contact_masks(d0, np.zeros((12, 3), bool), cfg)


def test_sdf_world_uses_transpose(box_sdf):
    # box of half extents 0.2 translated by +0.1 in x: point at x=0.5 is 0.2 outside
    pts = torch.tensor([[[0.5, 0.0, 0.0]]])
    phi = R.sdf_world(box_sdf, pts, torch.tensor([[0.1, 0.0, 0.0]]), torch.eye(3)[None])
    assert phi.item() == pytest.approx(0.2, abs=1e-6)
    from padhoi.objects.sdf import BoxUnionSDF

    slab = BoxUnionSDF(np.zeros((1, 3)), np.array([[0.4, 0.1, 0.1]]), np.eye(3)[None])
    rz = axis_angle_to_matrix(torch.tensor([0.0, 0.0, math.pi / 2]))[None]
    # rotated 90° about z the long axis is world y: (0, 0.3, 0) is inside, 0.1 from the end face
    assert R.sdf_world(
        slab, torch.tensor([[[0.0, 0.3, 0.0]]]), torch.zeros(1, 3), rz
    ).item() == pytest.approx(-0.1, abs=1e-6)
    g = R.sdf_gradient_world(slab, torch.tensor([[[0.0, 0.0, 0.3]]]), torch.zeros(1, 3), rz)
    assert torch.allclose(g, torch.tensor([[[0.0, 0.0, 1.0]]]), atol=1e-4)


def test_dilate_mask_zero_frames():
    m = np.array([[True], [False]])
    assert R.dilate_mask(m, 0).tolist() == [[True], [False]]
