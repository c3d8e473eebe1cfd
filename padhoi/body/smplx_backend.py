"""Official SMPL-H / SMPL-X body through the ``smplx`` package, mapped onto SMPL-22 (+2 hand joints).

The model files are read as data only (:func:`read_model_file`: ``.npz`` without pickle, ``.pkl`` through the
restricted unpickler of ``padhoi.safe_load``), copied to a temporary data-only ``.npz`` and loaded from it with
``smplx.create`` (flat hands, no PCA); their buffers are re-expressed
in padhoi's canonical body frame (Z-up, facing +X, left +Y). SMPL's native frame is Y-up, facing
+Z, left +X: ``v_native = A @ v_canonical`` with ``A = NATIVE_FROM_CANONICAL``. Converting SMPL
parameters: ``root_rot = R_native_root @ A``, ``local_rot = Aᵀ @ R_native_local @ A``,
``root_trans = transl + J_pelvis_native(betas)`` (see :func:`smpl_params_to_canonical`).

Finger (and SMPL-X jaw/eye) joints are held at identity (flat hand) and their skinning weights are
merged into their nearest SMPL-22 ancestor (wrist/head), which is exact for identity rotations.
Hand joints 22/23 = the left/right middle-finger base (SMPL-H 25/40, SMPL-X 28/43).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from padhoi.body.configuration_body import BodyConfig
from padhoi.body.kinematic import BodyModel

NATIVE_FROM_CANONICAL = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
HAND_JOINT_INDEX = {"smplh": (25, 40), "smplx": (28, 43)}
NUM_BODY = 22


def smpl_params_to_canonical(
    root_orient_aa: np.ndarray | torch.Tensor,
    pose_body_aa: np.ndarray | torch.Tensor,
) -> tuple:
    """Native SMPL axis-angles ``root_orient (..., 3)``, ``pose_body (..., 63)`` -> canonical
    ``root_rot (..., 3, 3)``, ``local_rot (..., 21, 3, 3)`` (numpy or torch, as given)."""
    from padhoi.geometry.rotations import axis_angle_to_matrix

    is_t = isinstance(root_orient_aa, torch.Tensor)
    a = torch.as_tensor(NATIVE_FROM_CANONICAL, dtype=root_orient_aa.dtype) if is_t else NATIVE_FROM_CANONICAL
    at = a.T
    r = axis_angle_to_matrix(root_orient_aa)
    pose = pose_body_aa.reshape(*pose_body_aa.shape[:-1], 21, 3)
    lr = axis_angle_to_matrix(pose)
    return r @ a, at @ lr @ a


def _resolve_model_file(path: Path, model_type: str, gender: str) -> Path:
    if path.is_file():
        return path
    stem = f"{model_type.upper()}_{gender.upper()}"
    for folder in (path / model_type, path):
        for ext in ("npz", "pkl"):
            cand = folder / f"{stem}.{ext}"
            if cand.exists():
                return cand
    raise FileNotFoundError(
        f"body.smplx_model_path={path}: no {stem}.npz/.pkl found in {path} or {path / model_type}; "
        "download the official model files and point body.smplx_model_path at their folder"
    )


def _model_globals() -> dict[tuple[str, str], Any]:
    """Allow-list of an SMPL-family ``.pkl`` beyond numpy: scipy sparse matrices (J_regressor), as inert stand-ins."""
    from padhoi.safe_load import Opaque

    out: dict[tuple[str, str], Any] = {}
    for fmt in ("csc", "csr", "coo"):
        stand_in = type(
            f"{fmt}_matrix", (Opaque,), {"sparse_format": fmt}
        )  # format: a class attribute in scipy
        for mod in ("scipy.sparse", f"scipy.sparse.{fmt}", f"scipy.sparse._{fmt}"):
            out[(mod, f"{fmt}_matrix")] = stand_in
    return out


def _dense(where: str, key: str, v: Any) -> np.ndarray | str | None:
    """A model-file value as a plain array: numpy as is, a pickled scipy sparse matrix densified, str kept,
    anything else (metadata dicts, ...) dropped."""
    from padhoi.safe_load import Opaque

    if isinstance(v, np.ndarray):
        return None if v.dtype.hasobject else v
    if isinstance(v, str):
        return v
    if isinstance(v, Opaque):
        import scipy.sparse as sp

        d = v.__dict__
        shape = d.get("_shape", d.get("shape"))
        fmt = str(getattr(v, "sparse_format", d.get("format", "")))
        try:
            if fmt in ("csc", "csr"):
                cls = sp.csc_matrix if fmt == "csc" else sp.csr_matrix
                return cls((d["data"], d["indices"], d["indptr"]), shape=tuple(shape)).toarray()
            if fmt == "coo":
                rc = tuple(d["coords"]) if "coords" in d else (d["row"], d["col"])  # scipy >= 1.13 / older
                return sp.coo_matrix((d["data"], rc), shape=tuple(shape)).toarray()
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {key!r} is not a readable scipy sparse matrix: {exc}") from exc
        raise ValueError(f"{where}: {key!r} is a sparse matrix of unknown format {fmt!r}")
    return None


def read_model_file(path: str | Path) -> dict[str, np.ndarray | str]:
    """An official SMPL-H / SMPL-X model file as ``{name: array}`` without running code from it: ``.npz`` with
    ``allow_pickle=False`` (object entries, which smplx does not use, are skipped), ``.pkl`` through the restricted
    unpickler (numpy + scipy sparse; chumpy-era files are refused: strip them with smplx's ``tools/clean_ch.py``)."""
    from padhoi.safe_load import load_pickle

    p = Path(path)
    out: dict[str, np.ndarray | str] = {}
    if p.suffix == ".npz":
        with np.load(p, allow_pickle=False) as z:
            for k in z.files:
                try:
                    out[k] = z[k]
                except ValueError:  # an object array: pickled, not read
                    continue
        return out
    data = load_pickle(
        p,
        _model_globals(),
        what="SMPL model file",
        hint="model .pkl files hold numpy arrays and scipy sparse matrices; a file with chumpy objects needs "
        "smplx's tools/clean_ch.py first (or use the .npz release)",
        encoding="latin1",
    )
    if not isinstance(data, dict):
        raise ValueError(f"{p}: an SMPL model file holds a dict, got {type(data).__name__}")
    for k, v in data.items():
        dv = _dense(str(p), str(k), v)
        if dv is not None:
            out[str(k)] = dv
    return out


class SmplxBody(BodyModel):
    """SMPL-H / SMPL-X through ``smplx`` in the canonical frame (see module docstring)."""

    backend_name = "smplx"

    def __init__(self, smplx_model, model_type: str, dtype: torch.dtype = torch.float32) -> None:
        self.model_type = model_type
        self.dtype = dtype
        self.smplx_model = smplx_model  # kept for reference/tests
        a = torch.as_tensor(NATIVE_FROM_CANONICAL, dtype=torch.float64)
        self._a = a.to(dtype)
        v_t = smplx_model.v_template.detach().double()  # (V, 3) native
        shapedirs = smplx_model.shapedirs.detach().double()  # (V, 3, B) native
        jreg = smplx_model.J_regressor.detach().double()  # (J, V)
        parents = smplx_model.parents.detach().cpu().numpy().astype(int)
        parents[0] = -1
        w = smplx_model.lbs_weights.detach().double()  # (V, J)
        n_joints = jreg.shape[0]
        left_hand, right_hand = HAND_JOINT_INDEX[model_type]
        if n_joints <= right_hand:
            raise ValueError(
                f"body.smplx_model_type={model_type!r}: model has {n_joints} joints, expected >= {right_hand + 1}; "
                "check the model file matches the type"
            )
        # merge weights of every joint >= 22 into its nearest SMPL-22 ancestor
        owner = np.arange(n_joints)
        for j in range(NUM_BODY, n_joints):
            k = j
            while k >= NUM_BODY:
                k = parents[k]
            owner[j] = k
        merged = torch.zeros(w.shape[0], NUM_BODY, dtype=torch.float64)
        merged.index_add_(1, torch.as_tensor(owner), w)
        self.weights = merged.to(dtype)
        self.num_betas = int(shapedirs.shape[-1])
        # canonical buffers: v_c = Aᵀ v_n  ->  row-vector form v_c = v_n @ A
        self._v_template = (v_t @ a).to(dtype)
        self._shapedirs = torch.einsum("vcb,cd->vdb", shapedirs, a).to(dtype)  # (V, 3, B)
        rows = list(range(NUM_BODY)) + [left_hand, right_hand]
        j_t = jreg @ v_t  # (J, 3) native
        j_dirs = torch.einsum("jv,vcb->jcb", jreg, shapedirs)  # (J, 3, B)
        self._j_template = (j_t[rows] @ a).to(dtype)
        self._j_dirs = torch.einsum("jcb,cd->jdb", j_dirs[rows], a).to(dtype)
        # pose correctives: posedirs (P, V*3) over joints 1..J-1, native; keep the 21 body joints
        posedirs = smplx_model.posedirs.detach().double()
        self._posedirs = posedirs[: 21 * 9].to(dtype)  # (189, V*3)
        self.faces = torch.as_tensor(np.asarray(smplx_model.faces, dtype=np.int64))
        self._vertex_sets = None

    @classmethod
    def from_config(cls, cfg: BodyConfig) -> SmplxBody:
        try:
            import smplx
        except ImportError as exc:  # pragma: no cover
            raise ImportError(
                "body.backend='smplx' needs the smplx package: pip install --no-deps smplx"
            ) from exc
        assert cfg.smplx_model_path is not None
        model_file = _resolve_model_file(
            Path(cfg.smplx_model_path).expanduser(), cfg.smplx_model_type, cfg.smplx_gender
        )
        kwargs = dict(
            model_type=cfg.smplx_model_type,
            gender=cfg.smplx_gender,
            num_betas=cfg.smplx_num_betas,
            use_pca=False,
            flat_hand_mean=True,
            ext=model_file.suffix[1:],
        )
        if cfg.smplx_model_type == "smplx":
            kwargs.update(use_face_contour=False)
        try:
            with tempfile.TemporaryDirectory(prefix="padhoi_smpl_") as tmp:
                # smplx.create takes the model type from the file name (<TYPE>_<GENDER>.npz)
                data_only = Path(tmp) / f"{cfg.smplx_model_type.upper()}_{cfg.smplx_gender.upper()}.npz"
                np.savez(data_only, **read_model_file(model_file))
                kwargs["ext"] = "npz"
                model = smplx.create(str(data_only), **kwargs)
        except Exception as exc:
            raise ValueError(
                f"body.smplx_model_path: could not load {model_file} as {cfg.smplx_model_type}: {exc}"
            ) from exc
        dtype = torch.float64 if cfg.dtype == "float64" else torch.float32
        return cls(model, cfg.smplx_model_type, dtype)

    def _shaped(self, betas, with_vertices):
        if betas is None:
            joints = self._j_template
            verts = self._v_template if with_vertices else None
            return verts, joints
        joints = self._j_template + torch.einsum("...b,jcb->...jc", betas, self._j_dirs)
        verts = (
            self._v_template + torch.einsum("...b,vcb->...vc", betas, self._shapedirs)
            if with_vertices
            else None
        )
        return verts, joints

    def _pose_correctives(self, local_rot):
        a = self._a
        native = a @ local_rot @ a.T  # (..., 21, 3, 3)
        eye = torch.eye(3, dtype=self.dtype)
        feat = (native - eye).flatten(-3)  # (..., 189)
        disp = (feat @ self._posedirs).unflatten(-1, (-1, 3))  # (..., V, 3) native
        return disp @ a


__all__ = ["SmplxBody", "NATIVE_FROM_CANONICAL", "smpl_params_to_canonical"]
