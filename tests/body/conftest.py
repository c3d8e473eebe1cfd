"""Fixtures: the shared anny build (session) and a tiny synthetic SMPL-H model file in the official format."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from padhoi.body.constants import SMPL_PARENTS

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def anny_body():
    """The anny SMPL-22 body, built once into BodyConfig().cache_dir (first build ~1 min, ~1.7 GB).
    Fails (does not skip) when the build cannot happen."""
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.body.kinematic import load_body_model

    return load_body_model(BodyConfig())


def smplh_parents() -> list[int]:
    parents = list(SMPL_PARENTS[:22])
    for wrist, start in ((20, 22), (21, 37)):
        for finger in range(5):
            base = start + 3 * finger
            parents += [wrist, base, base + 1]
    return parents


# canonical-frame T-pose joint positions (Z-up, facing +X, left +Y) of the 22 body joints
_BODY_CANON = np.array(
    [
        [0, 0, 0.95],
        [0, 0.09, 0.88],
        [0, -0.09, 0.88],
        [0, 0, 1.05],
        [0, 0.1, 0.5],
        [0, -0.1, 0.5],
        [0, 0, 1.18],
        [0, 0.1, 0.1],
        [0, -0.1, 0.1],
        [0, 0, 1.25],
        [0.12, 0.11, 0.03],
        [0.12, -0.11, 0.03],
        [0, 0, 1.45],
        [0, 0.07, 1.38],
        [0, -0.07, 1.38],
        [0.02, 0, 1.6],
        [0, 0.18, 1.4],
        [0, -0.18, 1.4],
        [0, 0.45, 1.4],
        [0, -0.45, 1.4],
        [0, 0.7, 1.4],
        [0, -0.7, 1.4],
    ]
)


def build_tiny_smplh(num_betas: int = 10, seed: int = 0) -> dict:
    """A 52-joint SMPL-H model dict (native frame: Y-up, facing +Z, left +X) with 3 vertices per joint;
    every triangle faces down (palms down) and each vertex is skinned to its joint and (a bit) its parent."""
    from padhoi.body.smplx_backend import NATIVE_FROM_CANONICAL as A

    rng = np.random.default_rng(seed)
    parents = smplh_parents()
    canon = np.zeros((52, 3))
    canon[:22] = _BODY_CANON
    for wrist, start, sign in ((20, 22, 1.0), (21, 37, -1.0)):
        for finger in range(5):
            for k in range(3):
                canon[start + 3 * finger + k] = canon[wrist] + [
                    0.03 * (finger - 2),
                    sign * 0.04 * (k + 1),
                    0.0,
                ]
    native_j = canon @ A.T
    verts, faces, weights = [], [], np.zeros((52 * 3, 52))
    for j in range(52):
        v0 = native_j[j] + rng.normal(scale=0.005, size=3)
        tri = [v0, v0 + [0.01, 0, 0], v0 + [0, 0, 0.01]]  # normal -Y native = -Z canonical (down)
        base = len(verts)
        verts += tri
        faces.append([base, base + 1, base + 2])
        for k in range(3):
            w_self = 0.8 if parents[j] >= 0 else 1.0
            weights[base + k, j] += w_self
            if parents[j] >= 0:
                weights[base + k, parents[j]] += 1 - w_self
    v = np.asarray(verts)
    nv = v.shape[0]
    jreg = np.zeros((52, nv))
    for j in range(52):
        jreg[j, 3 * j : 3 * j + 3] = 1 / 3  # joint = centroid of its triangle (~ its position)
    return {
        "v_template": v,
        "shapedirs": rng.normal(scale=0.01, size=(nv, 3, num_betas)),
        "posedirs": rng.normal(scale=0.002, size=(nv, 3, 51 * 9)),
        "J_regressor": jreg,
        "weights": weights,
        "kintree_table": np.stack([np.array([4294967295] + parents[1:], dtype=np.int64), np.arange(52)]),
        "f": np.asarray(faces, dtype=np.int64),
        "hands_componentsl": np.eye(45),
        "hands_componentsr": np.eye(45),
        "hands_meanl": np.zeros(45),
        "hands_meanr": np.zeros(45),
    }


@pytest.fixture(scope="session")
def tiny_smplh_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("smplh_models")
    (d / "smplh").mkdir()
    with open(d / "smplh" / "SMPLH_NEUTRAL.pkl", "wb") as fh:
        pickle.dump(build_tiny_smplh(), fh)
    return d


@pytest.fixture(scope="session")
def smplx_body(tiny_smplh_dir):
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.body.kinematic import load_body_model

    cfg = BodyConfig(
        backend="smplx",
        smplx_model_path=str(tiny_smplh_dir),
        smplx_model_type="smplh",
        smplx_num_betas=10,
        dtype="float64",
    )
    return load_body_model(cfg)


@pytest.fixture(scope="session")
def smplx_reference_model(tiny_smplh_dir):
    """smplx's own SMPLH model on the same file (tiny vertex_ids so its forward runs)."""
    import smplx

    keys = [
        "nose",
        "reye",
        "leye",
        "rear",
        "lear",
        "LBigToe",
        "LSmallToe",
        "LHeel",
        "RBigToe",
        "RSmallToe",
        "RHeel",
    ]
    keys += [s + t for s in "lr" for t in ("thumb", "index", "middle", "ring", "pinky")]
    return smplx.create(
        str(tiny_smplh_dir / "smplh" / "SMPLH_NEUTRAL.pkl"),
        model_type="smplh",
        ext="pkl",
        num_betas=10,
        use_pca=False,
        flat_hand_mean=True,
        vertex_ids={k: 0 for k in keys},
        dtype=torch.float64,
    )
