import numpy as np
import pytest

from padhoi.geometry.rotations import yaw_matrix
from padhoi.metrics import (
    average_contact_scores,
    contact_scores,
    hand_contact,
    hand_signed_distance,
    sequence_contact_scores,
    world_to_object,
)


def test_world_to_object_uses_transpose():
    # object rotated 90° about z and shifted: object +x points along world +y
    R = yaw_matrix(np.array([np.pi / 2]))
    t = np.array([[1.0, 2.0, 0.0]])
    p_world = np.array([[[1.0, 3.0, 0.0]]])  # one metre along world +y from the origin => object +x
    local = world_to_object(p_world, t, R)
    np.testing.assert_allclose(local[0, 0], [1.0, 0.0, 0.0], atol=1e-12)


def test_hand_signed_distance_rotated_anisotropic_box(long_box_sdf):
    # box long along its x axis, rotated 90° about z => long along world y.
    R = yaw_matrix(np.array([np.pi / 2]))
    t = np.zeros((1, 3))
    # left hand at world (0, 0.9, 0): inside the rotated box (local x = 0.9 < 1.0) => φ = -0.1 (dist to x face), min with y/z faces 0.1
    # right hand at world (0.3, 0, 0): local y = -0.3 => outside by 0.2
    hands = np.array([[[0.0, 0.9, 0.0], [0.3, 0.0, 0.0]]])
    phi = hand_signed_distance(hands, t, R, long_box_sdf)
    np.testing.assert_allclose(phi[0], [-0.1, 0.2], atol=1e-12)


def test_hand_joints_taken_from_24_joints(unit_box_sdf):
    joints = np.zeros((2, 24, 3))
    joints[:, 22] = [0.53, 0.0, 0.0]  # 3 cm off the +x face
    joints[:, 23] = [0.0, 0.7, 0.0]  # 20 cm off the +y face
    phi = hand_signed_distance(joints, np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)), unit_box_sdf)
    np.testing.assert_allclose(phi, [[0.03, 0.2], [0.03, 0.2]], atol=1e-12)
    np.testing.assert_array_equal(hand_contact(phi), [[True, False], [True, False]])


def test_contact_scores_hand_computed():
    pred = np.array([1, 1, 0, 0, 1, 0, 1, 1, 0, 0], dtype=bool)
    gt = np.array([1, 0, 0, 1, 1, 1, 1, 0, 0, 0], dtype=bool)
    # TP: frames 0,4,6 = 3; FP: 1,7 = 2; FN: 3,5 = 2
    s = contact_scores(pred, gt)
    assert (s.true_positive, s.false_positive, s.false_negative) == (3, 2, 2)
    assert s.precision == pytest.approx(0.6)
    assert s.recall == pytest.approx(0.6)
    assert s.f1 == pytest.approx(0.6)
    assert s.percent == pytest.approx(0.5)


def test_contact_either_hand_rule():
    pred = np.array([[1, 0], [0, 1], [0, 0], [0, 0]], dtype=bool)  # frames 0,1 in contact
    gt = np.array([[0, 1], [0, 0], [0, 0], [1, 1]], dtype=bool)  # frames 0,3
    s = contact_scores(pred, gt)
    assert (s.true_positive, s.false_positive, s.false_negative) == (1, 1, 1)
    assert s.percent == pytest.approx(0.5)


def test_zero_division_policies():
    none = np.zeros(5, dtype=bool)
    assert contact_scores(none, none).f1 == 0.0
    assert contact_scores(none, none, zero_division="one").precision == 1.0
    skipped = contact_scores(none, none, zero_division="skip")
    assert np.isnan(skipped.precision) and np.isnan(skipped.f1)
    good = contact_scores(np.ones(5, bool), np.ones(5, bool), zero_division="skip")
    avg = average_contact_scores([skipped, good])
    assert avg["C_F1"] == pytest.approx(1.0)  # skipped sequence left out
    assert avg["C_%"] == pytest.approx(0.5)  # C_% is always defined
    with pytest.raises(ValueError, match="zero_division"):
        contact_scores(none, none, zero_division="bad")  # type: ignore[arg-type]


def test_average_is_mean_over_sequences():
    a = contact_scores(np.array([1, 1], bool), np.array([1, 1], bool))  # P=R=F1=1
    b = contact_scores(np.array([1, 0, 0, 0], bool), np.array([0, 1, 0, 0], bool))  # 0
    avg = average_contact_scores([a, b])
    assert avg["C_prec"] == pytest.approx(0.5)
    assert avg["C_F1"] == pytest.approx(0.5)
    assert avg["C_%"] == pytest.approx((1.0 + 0.25) / 2)


def test_sequence_contact_scores_from_joints(unit_box_sdf):
    T = 4
    eye = np.tile(np.eye(3), (T, 1, 1))
    trans = np.zeros((T, 3))
    pred = np.zeros((T, 24, 3))
    gt = np.zeros((T, 24, 3))
    far = [0.0, 0.0, 2.0]
    pred[:, 22:24] = far
    gt[:, 22:24] = far
    pred[[0, 1], 22] = [0.52, 0, 0]  # contact at 0,1
    gt[[1, 2], 23] = [0, 0.54, 0]  # contact at 1,2
    s = sequence_contact_scores(pred, trans, eye, unit_box_sdf, gt_joints=gt)
    assert (s.true_positive, s.false_positive, s.false_negative) == (1, 1, 1)
    with pytest.raises(ValueError, match="gt_contact"):
        sequence_contact_scores(pred, trans, eye, unit_box_sdf)


def test_bad_shapes_raise(unit_box_sdf):
    with pytest.raises(ValueError, match="obj_rot"):
        hand_signed_distance(np.zeros((3, 2, 3)), np.zeros((3, 3)), np.zeros((3, 4)), unit_box_sdf)
    with pytest.raises(ValueError, match="hand_points"):
        hand_signed_distance(np.zeros((3, 5, 3)), np.zeros((3, 3)), np.zeros((3, 3, 3)), unit_box_sdf)
