"""Body backends: FK against their own reference output, joint-tree semantics, vertex sets, config."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from padhoi.body.kinematic import forward_kinematics
from padhoi.geometry import rotations as rot


def _rand_pose(n, seed=0, scale=0.4, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    root = rot.axis_angle_to_matrix(torch.randn(n, 3, generator=g, dtype=dtype))
    local = rot.axis_angle_to_matrix(scale * torch.randn(n, 21, 3, generator=g, dtype=dtype))
    trans = torch.randn(n, 3, generator=g, dtype=dtype)
    return trans, root, local


def test_smplx_backend_matches_smplx_output(smplx_body, smplx_reference_model):
    from padhoi.body.smplx_backend import NATIVE_FROM_CANONICAL

    n = 4
    g = torch.Generator().manual_seed(1)
    root_aa = torch.randn(n, 3, generator=g, dtype=torch.float64)
    body_aa = 0.4 * torch.randn(n, 63, generator=g, dtype=torch.float64)
    betas = torch.randn(n, 10, generator=g, dtype=torch.float64)
    transl = torch.randn(n, 3, generator=g, dtype=torch.float64)
    ref = smplx_reference_model(
        global_orient=root_aa,
        body_pose=body_aa,
        betas=betas,
        transl=transl,
        left_hand_pose=torch.zeros(n, 45, dtype=torch.float64),
        right_hand_pose=torch.zeros(n, 45, dtype=torch.float64),
        return_verts=True,
    )
    from padhoi.body.smplx_backend import smpl_params_to_canonical

    root_rot, local_rot = smpl_params_to_canonical(root_aa, body_aa)
    pelvis = ref.joints[:, 0]
    out = smplx_body.forward(pelvis, root_rot, local_rot, betas)
    assert torch.allclose(out.joints[:, :22], ref.joints[:, :22], atol=1e-6)
    assert torch.allclose(out.joints[:, 22], ref.joints[:, 25], atol=1e-6)  # L_Middle1
    assert torch.allclose(out.joints[:, 23], ref.joints[:, 40], atol=1e-6)  # R_Middle1
    verts = smplx_body.skin(pelvis, root_rot, local_rot, betas)
    assert torch.allclose(verts, ref.vertices, atol=1e-6)
    # pelvis = transl + native rest pelvis, as the loaders document
    a = torch.as_tensor(NATIVE_FROM_CANONICAL)
    j0 = smplx_body.rest_joints(betas)[:, 0] @ a.T
    assert torch.allclose(pelvis, transl + j0, atol=1e-6)


def test_generic_fk_matches_explicit_chain(anny_body):
    trans, root, local = _rand_pose(3, seed=2, dtype=torch.float32)
    rest = anny_body.rest_joints()
    joints, g = forward_kinematics(rest, trans, root, local)
    # walk the left arm chain by hand: pelvis->spine1->spine2->spine3->l_collar->l_shoulder->l_elbow->l_wrist
    chain = [0, 3, 6, 9, 13, 16, 18, 20]
    gr, p = root, trans
    for a, b in zip(chain[:-1], chain[1:], strict=False):
        p = p + (gr @ (rest[b] - rest[a])[:, None])[..., 0]
        gr = gr @ local[:, b - 1]
    assert torch.allclose(joints[:, 20], p, atol=1e-5)
    assert torch.allclose(g[:, 20], gr, atol=1e-5)


def test_anny_rest_mesh_matches_anny_output(anny_body):
    """Our shape stage reproduces anny's own (unposed) forward output, re-expressed in the canonical frame."""
    from padhoi.body.anny_backend import ANNY_FROM_CANONICAL

    model = anny_body._anny
    phen = {
        "height": torch.tensor([0.8], dtype=torch.float64),
        "weight": torch.tensor([0.3], dtype=torch.float64),
    }
    ref = model(phenotype_kwargs=phen)
    betas = torch.zeros(anny_body.num_betas)
    betas[anny_body.phenotype_names.index("height")] = 0.3
    betas[anny_body.phenotype_names.index("weight")] = -0.2
    coeffs = anny_body._coeffs(betas)
    verts_a = anny_body._v_template + torch.einsum("c,cvd->vd", coeffs, anny_body._v_dirs)
    ref_c = ref["vertices"][0].double() @ torch.as_tensor(ANNY_FROM_CANONICAL)
    # anny's forward places its 'Root' bone (between the feet) at the origin: compare up to translation
    shift = (ref_c - verts_a.double()).mean(0)
    assert torch.allclose(verts_a.double() + shift, ref_c, atol=1e-4)
    assert shift[:2].abs().max() < 0.05


def test_anny_tpose_convention(anny_body):
    j = anny_body.rest_joints()
    # arms horizontal along +-Y, straight; left = +Y; feet below pelvis; head above
    for chain, sign in (((16, 18, 20, 22), 1.0), ((17, 19, 21, 23), -1.0)):
        d = j[list(chain[1:])] - j[list(chain[:-1])]
        d = d / d.norm(dim=-1, keepdim=True)
        assert torch.allclose(d, torch.tensor([0.0, sign, 0.0]).expand_as(d), atol=1e-4)
    assert j[1, 1] > 0 > j[2, 1]
    assert j[15, 2] > j[12, 2] > j[0, 2] > j[4, 2] > j[7, 2]
    assert torch.allclose(
        j[:, 1],
        -j[[0, 2, 1, 3, 5, 4, 6, 8, 7, 9, 11, 10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20, 23, 22], 1],
        atol=2e-3,
    )
    eye = torch.eye(3).expand(21, 3, 3)
    verts = anny_body.skin(j[0], torch.eye(3), eye)
    assert torch.allclose(verts, anny_body.rest_vertices(), atol=1e-5)


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_joint_tree_semantics(backend, anny_body, smplx_body):
    body = anny_body if backend == "anny" else smplx_body
    dt = body.dtype
    rest = body.rest_joints()
    eye = torch.eye(3, dtype=dt).expand(21, 3, 3).clone()
    base = body.forward(rest[0], torch.eye(3, dtype=dt), eye).joints
    assert torch.allclose(base, rest, atol=1e-5)
    # raising the left shoulder (about +X, arm along +Y) raises the left wrist
    up = eye.clone()
    up[16 - 1] = rot.axis_angle_to_matrix(torch.tensor([0.8, 0.0, 0.0], dtype=dt))
    raised = body.forward(rest[0], torch.eye(3, dtype=dt), up).joints
    assert raised[20, 2] > base[20, 2] + 0.1
    assert torch.allclose(raised[21], base[21], atol=1e-6)
    # bending the left elbow (about -Z: the forearm along +Y swings forward) moves only the left wrist and hand joint
    bend = eye.clone()
    bend[18 - 1] = rot.axis_angle_to_matrix(torch.tensor([0.0, 0.0, -1.2], dtype=dt))
    bent = body.forward(rest[0], torch.eye(3, dtype=dt), bend).joints
    moved = (bent - base).norm(dim=-1) > 1e-6
    assert moved.nonzero()[:, 0].tolist() == [20, 22]
    assert bent[20, 0] > base[20, 0] + 0.05  # forward (+X)
    # the skinned mesh follows: left-hand vertices move, right-hand vertices do not
    v0 = body.skin(rest[0], torch.eye(3, dtype=dt), eye)
    v1 = body.skin(rest[0], torch.eye(3, dtype=dt), bend)
    left, right = body.vertex_ids("left_hand"), body.vertex_ids("right_hand")
    assert (v1[left] - v0[left]).norm(dim=-1).min() > 0.02
    if backend == "anny":  # (the tiny smplx model's random pose correctives move every vertex a little)
        assert torch.allclose(
            v1[right], v0[right], atol=2e-3
        )  # one anny right-hand vertex carries 6e-4 l_wrist weight


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_vertex_sets_and_shape(backend, anny_body, smplx_body):
    body = anny_body if backend == "anny" else smplx_body
    v = body.rest_vertices()
    j = body.rest_joints()
    for side, wrist, sign in (("left", 20, 1), ("right", 21, -1)):
        hand, palm = body.vertex_ids(f"{side}_hand"), body.vertex_ids(f"{side}_palm")
        assert hand.dtype == torch.long and len(palm) > 0
        assert set(palm.tolist()) <= set(hand.tolist())
        assert (sign * (v[hand, 1] - j[wrist, 1]) > -0.011).all()
    with pytest.raises(KeyError, match="left_palm"):
        body.vertex_ids("nose")
    betas = torch.zeros(body.num_betas, dtype=body.dtype)
    betas[0] = 0.5
    assert not torch.allclose(body.rest_joints(betas), j)
    with pytest.raises(ValueError, match="num_betas"):
        body.rest_joints(torch.zeros(body.num_betas + 1))


def test_anny_shape_changes_bone_lengths_and_grads(anny_body):
    i = anny_body.phenotype_names.index("height")
    betas = torch.zeros(anny_body.num_betas, requires_grad=True)
    tall = betas + torch.nn.functional.one_hot(torch.tensor(i), anny_body.num_betas).float() * 0.4
    jt, j0 = anny_body.rest_joints(tall), anny_body.rest_joints()
    assert (jt[15, 2] - jt[7, 2]) > (j0[15, 2] - j0[7, 2]) + 0.05  # taller: head-ankle distance grows
    trans, root, local = _rand_pose(2, seed=3, dtype=torch.float32)
    local = local.clone().requires_grad_(True)
    verts = anny_body.skin(trans, root, local, tall.expand(2, -1))
    assert verts.shape == (2, anny_body.num_vertices, 3)
    verts[:, anny_body.vertex_ids("left_palm")].sum().backward()
    assert betas.grad is not None and torch.isfinite(betas.grad).all() and betas.grad.abs().sum() > 0
    assert local.grad[:, 17].abs().sum() > 0  # left elbow influences the left palm
    assert local.grad[:, 18].abs().sum() == 0  # right elbow does not


def test_body_config_errors(tmp_path):
    from pydantic import ValidationError

    from padhoi.body.configuration_body import BodyConfig
    from padhoi.body.kinematic import load_body_model

    with pytest.raises(ValidationError, match="smplx_model_path"):
        BodyConfig(backend="smplx")
    with pytest.raises(ValidationError, match="anny_phenotypes"):
        BodyConfig(anny_phenotypes=("height", "shoe_size"))
    with pytest.raises(FileNotFoundError, match="SMPLH_NEUTRAL"):
        load_body_model(BodyConfig(backend="smplx", smplx_model_path=str(tmp_path)))
    assert BodyConfig().cache_dir.endswith("anny")


def test_load_body_model_is_cached(anny_body):
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.body.kinematic import load_body_model

    assert load_body_model(BodyConfig()) is anny_body


@pytest.mark.parametrize("backend", ["anny", "smplx"])
def test_skin_vertex_subset_equals_full_skin(backend, anny_body, smplx_body):
    body = anny_body if backend == "anny" else smplx_body
    dt = body.dtype
    gen = torch.Generator().manual_seed(0)
    t = 3
    local = rot.axis_angle_to_matrix(0.4 * torch.randn(t, 21, 3, generator=gen).to(dt))
    root = rot.axis_angle_to_matrix(0.3 * torch.randn(t, 3, generator=gen).to(dt))
    trans = torch.randn(t, 3, generator=gen).to(dt)
    betas = 0.3 * torch.randn(body.num_betas, generator=gen).to(dt)
    full = body.skin(trans, root, local, betas)
    shared = torch.randperm(body.num_vertices, generator=gen)[:40]
    assert torch.allclose(body.skin(trans, root, local, betas, vertex_ids=shared), full[:, shared], atol=1e-6)
    per_frame = torch.stack([torch.randperm(body.num_vertices, generator=gen)[:25] for _ in range(t)])
    got = body.skin(trans, root, local, betas, vertex_ids=per_frame)
    assert got.shape == (t, 25, 3)
    assert torch.allclose(got, torch.gather(full, 1, per_frame[..., None].expand(-1, -1, 3)), atol=1e-6)
    # the public correctives of a subset are those of the full mesh (None for anny)
    assert body.has_pose_correctives() == (backend == "smplx")
    corr = body.pose_correctives(local, shared)
    if backend == "smplx":
        assert corr.abs().max() > 0 and torch.allclose(corr, body.pose_correctives(local)[:, shared])
    else:
        assert corr is None and body.pose_correctives(local) is None
    with pytest.raises(ValueError, match="vertex_ids"):
        body.skin(trans, root, local, betas, vertex_ids=torch.tensor([body.num_vertices]))
    with pytest.raises(ValueError, match="leading dims"):
        body.skin(trans, root, local, betas, vertex_ids=per_frame[:2])


def test_local_from_global_inverts_the_chain_for_torch_and_numpy():
    from padhoi.body.constants import SMPL_PARENTS
    from padhoi.body.kinematic import local_from_global
    from padhoi.geometry.rotations import axis_angle_to_matrix

    local = axis_angle_to_matrix(torch.randn(5, 21, 3, generator=torch.Generator().manual_seed(0)))
    glob = [axis_angle_to_matrix(torch.randn(5, 3, generator=torch.Generator().manual_seed(1)))]
    for j in range(1, 22):  # global = parent's global @ local
        glob.append(glob[SMPL_PARENTS[j]] @ local[:, j - 1])
    glob = torch.stack(glob, 1)
    torch.testing.assert_close(local_from_global(glob), local, atol=1e-5, rtol=0)
    out = local_from_global(glob.numpy().astype(np.float64))
    assert isinstance(out, np.ndarray)
    np.testing.assert_allclose(out, local.numpy(), atol=1e-5)
