"""The synthetic SMPL-H-format test body and a smooth synthetic motion, shared by the retargeting tests
(imported directly by the test modules and conftest.py) and benchmarks/bench_retarget.py (which puts this folder on sys.path)."""

from __future__ import annotations

import types

import numpy as np
import torch
import trimesh

from padhoi.body.smplx_backend import NATIVE_FROM_CANONICAL
from padhoi.objects.sdf import BoxUnionSDF
from padhoi.retarget.body_utils import identity_pose

PALM_Z = 0.435  # m, the left palm (bottom face of the synthetic hand box) at root_trans 0, T-pose

# canonical T-pose joints (Z-up, facing +X, left +Y), metres
_BODY_JOINTS = np.array(
    [
        (0, 0, 0.93),
        (0, 0.09, 0.84),
        (0, -0.09, 0.84),
        (0, 0, 1.04),
        (0, 0.09, 0.45),
        (0, -0.09, 0.45),
        (0, 0, 1.17),
        (0, 0.09, 0.07),
        (0, -0.09, 0.07),
        (0, 0, 1.22),
        (0.12, 0.09, 0.02),
        (0.12, -0.09, 0.02),
        (0, 0, 1.44),
        (0, 0.07, 1.36),
        (0, -0.07, 1.36),
        (0.03, 0, 1.53),
        (0, 0.18, 1.38),
        (0, -0.18, 1.38),
        (0, 0.44, 1.38),
        (0, -0.44, 1.38),
        (0, 0.70, 1.38),
        (0, -0.70, 1.38),
    ],
    dtype=np.float64,
)
_PARENTS22 = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
# (joint, child-end point, half thickness) segments that carry skin
_SEGMENTS = [
    (0, 3, 0.10),
    (3, 6, 0.12),
    (6, 9, 0.13),
    (9, 12, 0.12),
    (12, 15, 0.06),
    (13, 16, 0.05),
    (14, 17, 0.05),
    (16, 18, 0.045),
    (17, 19, 0.045),
    (18, 20, 0.04),
    (19, 21, 0.04),
    (1, 4, 0.06),
    (2, 5, 0.06),
    (4, 7, 0.05),
    (5, 8, 0.05),
    (7, 10, 0.04),
    (8, 11, 0.04),
]


def _box_between(a: np.ndarray, b: np.ndarray, half: float, subdiv: int = 0) -> trimesh.Trimesh:
    lo, hi = np.minimum(a, b) - half, np.maximum(a, b) + half
    axis = int(np.argmax(np.abs(b - a)))
    lo[axis], hi[axis] = min(a[axis], b[axis]), max(a[axis], b[axis])
    m = trimesh.creation.box(bounds=np.stack([lo, hi]))
    for _ in range(subdiv):
        m = m.subdivide()
    return m


def build_synthetic_smplh(num_betas: int = 4, finger_curl: float = 0.0) -> types.SimpleNamespace:
    """An SMPL-H-format model object (native Y-up frame) with the attributes ``SmplxBody`` reads.

    ``finger_curl`` (m) > 0 adds "curled fingers" to each flat hand box: a block under the hand's distal end
    (last 3 cm) reaching ``finger_curl`` below the palm face, like anny's relaxed fingers below the hand joint."""
    joints = np.zeros((52, 3))
    joints[:22] = _BODY_JOINTS
    parents = np.zeros(52, dtype=np.int64)
    parents[:22] = _PARENTS22
    for _side, wrist, start, sgn in (("l", 20, 22, 1.0), ("r", 21, 37, -1.0)):
        for f in range(5):
            for k in range(3):
                j = start + 3 * f + k
                parents[j] = wrist if k == 0 else j - 1
                joints[j] = _BODY_JOINTS[wrist] + (0.03 * (f - 2), sgn * (0.09 + 0.03 * k), 0.0)
    verts, faces, owner = [], [], []
    for j, c, half in _SEGMENTS:
        m = _box_between(_BODY_JOINTS[j], _BODY_JOINTS[c], half)
        faces.append(m.faces + sum(len(v) for v in verts))
        verts.append(m.vertices)
        owner += [j] * len(m.vertices)
    for wrist, sgn in ((20, 1.0), (21, -1.0)):  # flat hand boxes (palm = bottom face), subdivided
        a = _BODY_JOINTS[wrist]
        lo = a + np.array([-0.04, 0.0 if sgn > 0 else -0.18, -0.015])
        m = trimesh.creation.box(bounds=np.stack([lo, lo + np.array([0.08, 0.18, 0.03])]))
        m = m.subdivide().subdivide()
        faces.append(m.faces + sum(len(v) for v in verts))
        verts.append(m.vertices)
        owner += [wrist] * len(m.vertices)
        if finger_curl > 0:
            y0 = 0.15 if sgn > 0 else -0.18
            f_lo = a + np.array([-0.04, y0, -0.015 - finger_curl])
            m = (
                trimesh.creation.box(bounds=np.stack([f_lo, f_lo + np.array([0.08, 0.03, finger_curl])]))
                .subdivide()
                .subdivide()
            )
            faces.append(m.faces + sum(len(v) for v in verts))
            verts.append(m.vertices)
            owner += [wrist] * len(m.vertices)
    n_skin = sum(len(v) for v in verts)
    verts.append(joints.copy())  # one vertex per joint, picked by the joint regressor
    owner += list(range(52))
    v_c = np.concatenate(verts)
    faces = np.concatenate(faces)
    v = len(v_c)
    weights = np.zeros((v, 52))
    weights[np.arange(v), owner] = 1.0
    jreg = np.zeros((52, v))
    jreg[np.arange(52), n_skin + np.arange(52)] = 1.0
    dirs_c = np.zeros((v, 3, num_betas))
    dirs_c[:, :, 0] = 0.1 * v_c * np.array([0, 0, 1.0])  # height
    arm = (np.abs(v_c[:, 1]) > 0.07) & (v_c[:, 2] > 1.3)
    dirs_c[arm, 1, 1] = 0.3 * np.sign(v_c[arm, 1]) * (np.abs(v_c[arm, 1]) - 0.07)  # arm length
    leg = v_c[:, 2] < 0.84
    dirs_c[leg, 2, 2] = -0.3 * (0.84 - v_c[leg, 2])  # leg length
    if num_betas > 3:
        dirs_c[:, 1, 3] = 0.1 * v_c[:, 1]  # width
    a = NATIVE_FROM_CANONICAL
    v_n = v_c @ a.T
    dirs_n = np.einsum("ij,vjb->vib", a, dirs_c)
    t = lambda x: torch.as_tensor(x, dtype=torch.float32)  # noqa: E731
    return types.SimpleNamespace(
        v_template=t(v_n),
        shapedirs=t(dirs_n),
        J_regressor=t(jreg),
        parents=torch.as_tensor(parents),
        lbs_weights=t(weights),
        posedirs=torch.zeros(51 * 9, v * 3),
        faces=faces.astype(np.int64),
    )


def synthetic_motion(frames: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth walking-in-place-like motion: pelvis ``(T,3)``, root ``(T,3,3)``, local ``(T,21,3,3)``."""
    from padhoi.geometry.rotations import axis_angle_to_matrix

    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 30.0
    amp = rng.uniform(0.2, 0.6, size=(21, 3)) * (rng.random((21, 3)) < 0.4)
    freq = rng.uniform(0.5, 1.5, size=(21, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(21, 3))
    aa = amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)
    local = axis_angle_to_matrix(aa)
    yaw = 0.3 * np.sin(t)
    root = axis_angle_to_matrix(np.stack([0.05 * np.sin(2 * t), 0.05 * np.cos(t), yaw], -1))
    pelvis = np.stack([0.5 * t, 0.1 * np.sin(t), 0.93 + 0.02 * np.sin(4 * t)], -1)
    return pelvis, root, local


def palm_box_scene(body, frames: int, gap: float, half_extents: tuple[float, float, float], centre_y: float):
    """T-pose ``frames`` (pelvis fixed) over a box whose top lies ``gap`` m under the left palm, centred at
    ``(0, centre_y)``; contact on every frame, left hand only.
    Returns ``(pelvis (T,3), root, local, betas, sdf, contacts (T,2))`` as ``refine_motion`` takes them."""
    root, local = identity_pose(frames)
    b = torch.zeros(body.num_betas)
    pelvis = body.forward(torch.zeros(1, 3), root[:1], local[:1], b).joints[0, 0].expand(frames, 3).clone()
    half = np.array([half_extents])
    sdf = BoxUnionSDF(np.array([[0.0, centre_y, PALM_Z - gap - half[0, 2]]]), half, np.eye(3)[None])
    contacts = np.zeros((frames, 2), bool)
    contacts[:, 0] = True
    return pelvis, root, local, b, sdf, contacts


def reference_predict_rotations(
    model, features: torch.Tensor, batch_size: int = 7, decode_frames: int = 1
) -> tuple[torch.Tensor, torch.Tensor]:
    """The former ``predict_rotations``: ``model.forward`` on contiguous copies of the windows, batched, each
    window's last ``decode_frames`` frames kept → root ``(T, 3, 3)``, local ``(T, 21, 3, 3)``: the reference the fast
    inference is tested and benchmarked against (tests/retarget/test_retarget_inference.py, benchmarks/bench_retarget.py)."""
    from padhoi.geometry.rotations import rot6d_to_matrix
    from padhoi.retarget.modeling_retarget import sliding_windows

    with torch.no_grad():
        t = features.shape[0]
        ends = torch.arange(t - 1, -1, -decode_frames).flip(0)
        wins = sliding_windows(features, model.config.window)[ends]
        roots, locs = [], []
        for s in range(0, wins.shape[0], batch_size):
            r6, p6 = model(wins[s : s + batch_size].contiguous())
            roots.append(r6[:, -decode_frames:])
            locs.append(p6[:, -decode_frames:])
        root6, local6 = torch.cat(roots), torch.cat(locs)
        frames = ends[:, None] - torch.arange(decode_frames - 1, -1, -1)[None, :]
        keep = frames >= 0
        order = torch.argsort(frames[keep])
        return rot6d_to_matrix(root6[keep][order]), rot6d_to_matrix(local6[keep][order])
