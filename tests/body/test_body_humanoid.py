"""Rotation round trips, humanoid FK and the 270-d retargeter feature on known motions."""

from __future__ import annotations

import numpy as np
import torch

from padhoi.body.constants import HUMANOID_BODY_NAMES, HUMANOID_OFFSETS, HUMANOID_PARENTS
from padhoi.body.humanoid import (
    ARM_REST_CORRECTION,
    humanoid_features,
    humanoid_fk,
    humanoid_local_quats,
    smpl_to_humanoid_bodies,
)
from padhoi.geometry import rotations as rot


def test_rotation_round_trips_incl_identity_and_pi():
    rng = np.random.default_rng(0)
    aa = rng.normal(size=(200, 3))
    aa[:3] = [[0, 0, 0], [1e-9, 0, 0], [np.pi, 0, 0]]
    aa[3] = [0, np.pi - 1e-7, 0]
    m = rot.axis_angle_to_matrix(aa)
    assert np.allclose(rot.quat_to_matrix(rot.matrix_to_quat(m)), m, atol=1e-7)
    assert np.allclose(rot.axis_angle_to_matrix(rot.matrix_to_axis_angle(m)), m, atol=1e-6)
    assert np.allclose(rot.rot6d_to_matrix(rot.matrix_to_rot6d(m)), m, atol=1e-9)
    t = torch.tensor(aa[:10], requires_grad=True)
    rot.matrix_to_rot6d(rot.axis_angle_to_matrix(t)).sum().backward()
    assert torch.isfinite(t.grad).all()


def _rest_motion(t=10, fps=30.0):
    root_pos = np.zeros((t, 3)) + [0, 0, 0.9]
    root_q = np.tile([1.0, 0, 0, 0], (t, 1))
    local = np.tile([1.0, 0, 0, 0], (t, 14, 1))
    return root_pos, root_q, local


def test_humanoid_fk_rest_and_inverse():
    rp, rq, lq = _rest_motion(3)
    pos, quat = humanoid_fk(rp, rq, lq)
    off = np.asarray(HUMANOID_OFFSETS)
    assert np.allclose(pos[0, 1], rp[0] + off[1])  # torso
    assert np.allclose(pos[0, 5], rp[0] + off[1] + off[3] + off[4] + off[5])  # right hand
    rng = np.random.default_rng(1)
    lq2 = rot.axis_angle_to_quat(rng.normal(scale=0.5, size=(3, 14, 3)))
    _, q2 = humanoid_fk(rp, rq, lq2)
    assert np.allclose(np.abs((humanoid_local_quats(q2) * lq2).sum(-1)), 1.0, atol=1e-9)
    pt, _ = humanoid_fk(torch.tensor(rp), torch.tensor(rq), torch.tensor(lq2))
    assert np.allclose(pt.numpy(), humanoid_fk(rp, rq, lq2)[0])


def test_features_constant_root_translation():
    fps, v = 30.0, np.array([1.5, -0.5, 0.0])
    rp, rq, lq = _rest_motion(12, fps)
    rp = rp + np.arange(12)[:, None] / fps * v
    yaw = np.pi / 2  # facing +Y: heading-frame velocity must be the world velocity rotated by -90°
    rq = np.tile(rot.yaw_quat(np.array(yaw)), (12, 1))
    pos, quat = humanoid_fk(rp, rq, lq)
    f = humanoid_features(pos, quat, fps).reshape(12, 15, 18)
    expected = np.array([v[1], -v[0], 0.0])
    assert np.allclose(f[:, :, 12:15], expected, atol=1e-9)  # every body moves with the root
    assert np.allclose(f[:, :, 15:18], 0.0, atol=1e-9)
    ident6 = np.array([1.0, 0, 0, 0, 1, 0])
    assert np.allclose(f[:, :, 0:6], ident6) and np.allclose(f[:, :, 6:12], ident6)  # heading removed


def test_features_known_joint_rotation_and_spin():
    fps, t = 30.0, 8
    rp, rq, lq = _rest_motion(t, fps)
    elbow = 4  # right_lower_arm (body index) -> local index 3
    ang = 0.7
    lq[:, elbow - 1] = rot.axis_angle_to_quat(np.array([0.0, ang, 0.0]))
    w = 2.0  # root spins about +Z at 2 rad/s
    rq = rot.yaw_quat(np.arange(t) / fps * w)
    pos, quat = humanoid_fk(rp, rq, lq)
    f = humanoid_features(pos, quat, fps).reshape(t, 15, 18)
    r_local = rot.axis_angle_to_matrix(np.array([0.0, ang, 0.0]))
    assert np.allclose(f[:, elbow, 0:6], rot.matrix_to_rot6d(r_local), atol=1e-9)
    assert np.allclose(
        f[:, elbow + 1, 6:12], rot.matrix_to_rot6d(r_local), atol=1e-9
    )  # hand inherits it globally
    assert np.allclose(f[:, :, 15:18], [0, 0, w], atol=1e-6)  # every body spins with the root
    ft = humanoid_features(torch.tensor(pos), torch.tensor(quat), fps)
    assert ft.shape == (t, 270) and np.allclose(ft.numpy(), f.reshape(t, 270))


def test_smpl_to_humanoid_bodies_rest(anny_body):
    rest = anny_body.rest_joints()
    out = anny_body.forward(rest[0], torch.eye(3), torch.eye(3).expand(21, 3, 3))
    pos, quat = smpl_to_humanoid_bodies(out.joints[None], out.global_rot[None])
    assert pos.shape == (1, 15, 3) and quat.shape == (1, 15, 4)
    arms = [HUMANOID_BODY_NAMES.index(n) for n in ARM_REST_CORRECTION]
    others = [b for b in range(15) if b not in arms]
    assert torch.allclose(quat[0, others], torch.tensor([1.0, 0, 0, 0]).expand(len(others), 4), atol=1e-6)
    assert pos[0, 3, 1] < 0 < pos[0, 6, 1]  # right upper arm at -Y, left at +Y (same frame as the humanoid)


def test_smpl_to_humanoid_bodies_bones_point_like_smpl(anny_body):
    """Posing the humanoid with the reported rotations points each arm/leg bone where SMPL's points (any pose)."""
    g = torch.Generator().manual_seed(0)
    local = rot.axis_angle_to_matrix(0.6 * torch.randn(4, 21, 3, generator=g, dtype=torch.float64)).float()
    rest = anny_body.rest_joints()
    out = anny_body.forward(
        rest[0].expand(4, 3),
        rot.axis_angle_to_matrix(0.3 * torch.randn(4, 3, generator=g, dtype=torch.float64)).float(),
        local,
    )
    pos, quat = smpl_to_humanoid_bodies(out.joints, out.global_rot)
    hpos, _ = humanoid_fk(pos[:, 0], quat[:, 0], humanoid_local_quats(quat))
    for child in ("right_lower_arm", "left_lower_arm", "right_hand", "left_hand", "right_shin", "left_shin"):
        b = HUMANOID_BODY_NAMES.index(child)
        p = HUMANOID_PARENTS[b]
        h_dir = torch.nn.functional.normalize(hpos[:, b] - hpos[:, p], dim=-1)
        s_dir = torch.nn.functional.normalize(pos[:, b] - pos[:, p], dim=-1)
        cos = (h_dir * s_dir).sum(-1)
        assert torch.all(cos > 0.97), (child, cos)
