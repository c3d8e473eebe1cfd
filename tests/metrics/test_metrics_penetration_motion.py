import numpy as np
import pytest

from padhoi.geometry.rotations import yaw_matrix
from padhoi.metrics import (
    floor_penetration,
    foot_sliding,
    hand_jpe,
    hand_penetration,
    mpjpe,
    object_centroids,
    object_orientation_error,
    object_translation_error,
    root_translation_error,
    start_end_object_error,
    waypoint_xy_error,
)


def test_hand_penetration_hand_computed(unit_box_sdf):
    # 2 frames x 2 vertices; object at (1,0,0). Frame 0: vertex 4 cm inside +x face region, vertex outside.
    trans = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    rot = np.tile(np.eye(3), (2, 1, 1))
    verts = np.array(
        [
            [[1.46, 0.0, 0.0], [3.0, 0.0, 0.0]],  # depth 0.04, 0
            [[1.0, 0.0, 0.0], [1.0, 0.0, 0.9]],  # centre: depth 0.5, outside: 0
        ]
    )
    # mean depth = (0.04 + 0 + 0.5 + 0)/4 = 0.135 m = 13.5 cm
    assert hand_penetration(verts, trans, rot, unit_box_sdf) == pytest.approx(13.5)


def test_hand_penetration_rotated_object_uses_transpose(long_box_sdf):
    # long box rotated +30° about z; a vertex along the rotated long axis at 0.8 m is inside by
    # 0.1 m (nearest faces: y/z at 0.1). With R instead of Rᵀ it would map to -60° and lie outside.
    ang = np.pi / 6
    R = yaw_matrix(np.array([ang]))
    v = np.array([[[0.8 * np.cos(ang), 0.8 * np.sin(ang), 0.0]]])
    assert hand_penetration(v, np.zeros((1, 3)), R, long_box_sdf) == pytest.approx(10.0)


def test_floor_penetration():
    pts = np.zeros((2, 3, 3))
    pts[0, :, 2] = [0.5, -0.02, 0.1]  # 2 cm below
    pts[1, :, 2] = [0.5, 0.3, 0.1]  # above
    assert floor_penetration(pts) == pytest.approx(1.0)
    assert floor_penetration(pts, floor_height=0.2) == pytest.approx((22.0 + 10.0) / 2)


def test_mpjpe_root_relative():
    gt = np.random.default_rng(0).normal(size=(5, 24, 3))
    shifted = gt + np.array([1.0, -2.0, 0.5])  # global offset: root-relative error 0
    assert mpjpe(shifted, gt) == pytest.approx(0.0, abs=1e-9)
    moved = gt.copy()
    moved[:, 5] += [0.0, 0.03, 0.04]  # one joint 5 cm off in every frame => 5/24 cm
    assert mpjpe(moved, gt) == pytest.approx(5.0 / 24.0)
    assert mpjpe(shifted, gt, root_relative=False) == pytest.approx(np.linalg.norm([1.0, -2.0, 0.5]) * 100)


def test_hand_jpe_and_root_error():
    gt = np.zeros((2, 24, 3))
    pred = gt.copy()
    pred[:, 22] = [0.1, 0, 0]  # 10 cm on the left hand, 0 right => 5 cm
    assert hand_jpe(pred, gt) == pytest.approx(5.0)
    pred[0, 0] = [0.0, 0.03, 0.04]  # root 5 cm off in frame 0 only
    assert root_translation_error(pred, gt) == pytest.approx(2.5)
    assert root_translation_error(pred[:, 0], gt[:, 0]) == pytest.approx(2.5)


def test_object_errors():
    T = 3
    gt_t = np.zeros((T, 3))
    pr_t = gt_t.copy()
    pr_t[2] = [0.3, 0.4, 0.0]  # 50 cm at the last frame
    assert object_translation_error(pr_t, gt_t) == pytest.approx(50.0 / 3)
    ts, te = start_end_object_error(pr_t, gt_t[0], gt_t[-1])
    assert ts == pytest.approx(0.0) and te == pytest.approx(50.0)
    assert waypoint_xy_error(pr_t, [1, 2], np.array([[0.0, 0.0], [0.0, 0.4]])) == pytest.approx(
        (0.0 + 30.0) / 2
    )
    # centroid offset rotates with the object
    rot = np.tile(yaw_matrix(np.array(np.pi / 2)), (T, 1, 1))
    cen = object_centroids(gt_t, rot, np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(cen, np.tile([0.0, 1.0, 0.0], (T, 1)), atol=1e-12)


def test_object_orientation_error():
    eye = np.tile(np.eye(3), (2, 1, 1))
    assert object_orientation_error(eye, eye) == pytest.approx(0.0)
    # 90° about z: I - Rz(90) = [[1,1,0],[-1,1,0],[0,0,0]] => Frobenius 2; 180° => 2√2
    pred = np.stack([yaw_matrix(np.array(np.pi / 2)), yaw_matrix(np.array(np.pi))])
    assert object_orientation_error(pred, eye) == pytest.approx((2.0 + 2 * np.sqrt(2)) / 2)


def test_foot_sliding_hand_computed():
    T = 3
    joints = np.zeros((T, 24, 3))
    joints[..., 2] = 1.0  # everything high (no contact)
    # left ankle (7) on the floor, sliding 1 cm per frame along x  => weight 1, 2 cm over 2 pairs => 1 cm/frame
    joints[:, 7] = [[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]]
    # left toe (10) at h = 0.02 (half of 0.04): weight 2 - 2^0.5; slides 2 cm once then stays
    joints[:, 10] = [[0.0, 0, 0.02], [0.02, 0, 0.02], [0.02, 0, 0.02]]
    expected_toe = 0.02 * (2 - np.sqrt(2)) / 2
    expected = (0.01 + expected_toe + 0 + 0) / 4 * 100
    assert foot_sliding(joints) == pytest.approx(expected)
    with pytest.raises(ValueError, match="joints"):
        foot_sliding(joints[:1])


def test_shape_errors():
    with pytest.raises(ValueError, match="same shape"):
        mpjpe(np.zeros((2, 24, 3)), np.zeros((3, 24, 3)))
    with pytest.raises(ValueError, match="waypoint_xy"):
        waypoint_xy_error(np.zeros((4, 3)), [1, 2], np.zeros((3, 2)))
