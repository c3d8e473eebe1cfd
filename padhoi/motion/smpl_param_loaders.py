"""Loaders of SMPL-parameter motion files (OMOMO joblib sequences, AMASS ``.npz``) -> smpl22 ``MotionRecord``
(canonical Z-up frame, metres, wxyz; OMOMO at 30 fps, AMASS at its own rate).

**OMOMO joblib** (``*_diffusion_manip_seq_joints24.p``, docs/conventions.md#omomo-joblib-format):
SMPL-X native-frame axis-angles -> canonical via ``smpl_params_to_canonical``; pelvis = ``trans - trans2joint``; object pose
as given (OMOMO mesh frame, ``meta['obj_frame']='omomo_mesh'``; moved to the AABB centre when
``captured_objects/<obj>_cleaned_simplified.obj`` is found next to the file); ``obj_scale`` in meta.

**AMASS** ``.npz`` (``poses (T, 156|165)``, ``trans (T, 3)``, ``betas``, ``mocap_framerate``, Z-up
world): native SMPL-H axis-angles -> canonical; pelvis = ``trans + J_pelvis(betas)`` from the smplx
body model when it is one with matching betas, else the SMPL-H mean-shape pelvis
``SMPLH_MEAN_PELVIS`` (approximation, ``meta['pelvis_offset']='mean'``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from padhoi.geometry import rotations as rot
from padhoi.motion.record import MotionRecord, MotionRecordError, check_plausible
from padhoi.motion.source_common import TARGET_FPS

SMPLH_MEAN_PELVIS = np.array(
    [-0.0018, -0.2233, 0.0282]
)  # native-frame rest pelvis of the mean SMPL-H body (m)

# --------------------------------------------------------------------------- OMOMO joblib
_OMOMO_KEYS = (
    "seq_name",
    "trans",
    "root_orient",
    "pose_body",
    "betas",
    "trans2joint",
    "obj_trans",
    "obj_rot",
)


def omomo_record_from_dict(seq: dict, where: str = "<omomo>", mesh_dir: Path | None = None) -> MotionRecord:
    """One OMOMO sequence dict (docs/conventions.md#omomo-joblib-format) -> smpl22 record (30 fps, Z-up)."""
    from padhoi.body.smplx_backend import smpl_params_to_canonical

    if not isinstance(seq, dict):
        raise MotionRecordError(f"{where}: an OMOMO sequence must be a dict, got {type(seq).__name__}")
    missing = [k for k in _OMOMO_KEYS if k not in seq]
    if missing:
        raise MotionRecordError(f"{where}: OMOMO sequence lacks keys {missing} (needs {list(_OMOMO_KEYS)})")
    name = str(seq["seq_name"])
    trans = np.asarray(seq["trans"], dtype=np.float64)
    t = trans.shape[0]
    shapes = {"trans": (t, 3), "root_orient": (t, 3), "pose_body": (t, 63), "obj_rot": (t, 3, 3)}
    for k, s in shapes.items():
        if np.asarray(seq[k]).shape != s:
            raise MotionRecordError(
                f"{where} [{name}]: {k} has shape {np.asarray(seq[k]).shape}, expected {s}"
            )
    check_plausible(
        f"{where} [{name}]",
        fps=TARGET_FPS,
        frames=t,
        positions={k: seq[k] for k in ("trans", "trans2joint", "obj_trans")},
        values={k: seq.get(k) for k in ("root_orient", "pose_body", "betas", "obj_rot", "obj_scale")},
    )
    obj_trans = np.asarray(seq["obj_trans"], dtype=np.float64).reshape(t, 3)
    root_rot, local_rot = smpl_params_to_canonical(
        np.asarray(seq["root_orient"], np.float64), np.asarray(seq["pose_body"], np.float64)
    )
    pelvis = trans - np.asarray(seq["trans2joint"], np.float64).reshape(1, 3)
    obj_rot = np.asarray(seq["obj_rot"], np.float64)
    obj_q = rot.matrix_to_quat(obj_rot)
    parts = name.split("_")
    obj_name = parts[1] if len(parts) >= 3 else "unknown"
    meta = {
        "format": "omomo",
        "subject": parts[0],
        "gender": str(seq.get("gender", "neutral")),
        "obj_frame": "omomo_mesh",
        "betas_model": "smplx",
    }
    if "obj_scale" in seq:
        scale = np.asarray(seq["obj_scale"], np.float64).reshape(-1)
        meta["obj_scale"] = float(np.median(scale))
    mesh = mesh_dir / f"{obj_name}_cleaned_simplified.obj" if mesh_dir is not None else None
    if mesh is not None and mesh.exists():
        import trimesh

        centre = np.asarray(trimesh.load(mesh, force="mesh", process=False).bounds).mean(0) * meta.get(
            "obj_scale", 1.0
        )
        obj_trans = obj_trans + (obj_rot @ centre[:, None])[..., 0]
        meta["obj_frame"] = "aabb_centre"
    return MotionRecord(
        name=name,
        fps=TARGET_FPS,
        skeleton="smpl22",
        root_trans=pelvis,
        root_rot=rot.matrix_to_quat(root_rot),
        local_rot=rot.matrix_to_quat(local_rot),
        betas=np.asarray(seq["betas"], np.float64).reshape(-1),
        obj_id=f"omomo_{obj_name}",
        obj_trans=obj_trans,
        obj_rot=obj_q,
        task="carry",
        text=f"A person interacts with a {obj_name}.",
        source="real",
        meta=meta,
    )


def load_omomo_joblib(path: str | Path) -> list[MotionRecord]:
    """A ``*_diffusion_manip_seq_joints24.p`` joblib file -> records (sorted by sequence name). Read through
    the restricted unpickler (``padhoi.safe_load``): arrays, dicts, lists and scalars only, no code."""
    from padhoi.safe_load import UnsafeDataError, load_joblib

    p = Path(path)
    try:
        data = load_joblib(p, what="OMOMO joblib file")
    except UnsafeDataError as exc:
        raise MotionRecordError(str(exc)) from None
    except Exception as exc:
        raise MotionRecordError(f"{p}: cannot read as an OMOMO joblib file: {exc}") from exc
    if not isinstance(data, dict):
        raise MotionRecordError(f"{p}: expected a dict of sequences, got {type(data).__name__}")
    mesh_dir = p.parent / "captured_objects"
    recs = [omomo_record_from_dict(v, where=f"{p}[{k}]", mesh_dir=mesh_dir) for k, v in data.items()]
    return sorted(recs, key=lambda r: r.name)


# --------------------------------------------------------------------------- AMASS
_AMASS_KEYS = ("poses", "trans", "betas", "mocap_framerate", "mocap_frame_rate", "gender")


def load_amass_npz(path: str | Path, body=None, name: str | None = None) -> MotionRecord:
    """One AMASS-style ``.npz`` -> smpl22 record at its own fps (resample afterwards). Only the entries used are
    read, without pickle (an object-array entry among them is refused: unpickling it could run code)."""
    from padhoi.body.smplx_backend import NATIVE_FROM_CANONICAL, smpl_params_to_canonical

    p = Path(path)
    d: dict[str, np.ndarray] = {}
    try:
        with np.load(p, allow_pickle=False) as z:
            for k in _AMASS_KEYS:
                if k in z.files:
                    try:
                        d[k] = z[k]
                    except ValueError as exc:
                        if "allow_pickle" not in str(exc):
                            raise
                        raise MotionRecordError(
                            f"{p}: npz entry {k!r} is a pickled object array; refusing to unpickle it "
                            "(only numeric/string arrays are data)"
                        ) from None
    except MotionRecordError:
        raise
    except Exception as exc:
        raise MotionRecordError(f"{p}: cannot read .npz: {exc}") from exc
    for k in ("poses", "trans"):
        if k not in d:
            raise MotionRecordError(
                f"{p}: AMASS npz lacks {k!r} (needs poses (T, 156|165), trans (T, 3), mocap_framerate)"
            )
    fps_key = (
        "mocap_framerate"
        if "mocap_framerate" in d
        else "mocap_frame_rate"
        if "mocap_frame_rate" in d
        else None
    )
    if fps_key is None:
        raise MotionRecordError(f"{p}: AMASS npz lacks 'mocap_framerate'")
    poses = np.asarray(d["poses"], np.float64)
    trans = np.asarray(d["trans"], np.float64)
    if poses.ndim != 2 or poses.shape[1] < 66 or trans.shape != (poses.shape[0], 3):
        raise MotionRecordError(
            f"{p}: poses must be (T, >=66) and trans (T, 3), got {poses.shape} and {trans.shape}"
        )
    betas = np.asarray(d["betas"], np.float64).reshape(-1) if "betas" in d else None
    fps = np.asarray(d[fps_key])
    if fps.size != 1 or not np.issubdtype(fps.dtype, np.number):
        raise MotionRecordError(
            f"{p}: {fps_key!r} must be one number (frames/s), got {fps.dtype} {fps.shape}"
        )
    check_plausible(
        str(p),
        fps=float(fps.reshape(())),
        fps_field=fps_key,
        frames=poses.shape[0],
        positions={"trans": trans},
        values={"poses": poses, "betas": betas},
    )
    root_rot, local_rot = smpl_params_to_canonical(poses[:, :3], poses[:, 3:66])
    meta = {
        "format": "amass",
        "file": p.name,
        "gender": str(d.get("gender", "neutral")),
        "betas_model": "smplh",
    }
    pelvis_native = SMPLH_MEAN_PELVIS
    meta["pelvis_offset"] = "mean"
    if body is not None and getattr(body, "backend_name", "") == "smplx" and betas is not None:
        import torch

        b = betas[: body.num_betas]
        if b.shape[0] == body.num_betas:
            j0 = body.rest_joints(torch.as_tensor(b, dtype=body.dtype))[0].double().numpy()
            pelvis_native = NATIVE_FROM_CANONICAL @ j0
            meta["pelvis_offset"] = "body_model"
    return MotionRecord(
        name=name or p.stem,
        fps=float(fps.reshape(())),
        skeleton="smpl22",
        root_trans=trans + pelvis_native,
        root_rot=rot.matrix_to_quat(root_rot),
        local_rot=rot.matrix_to_quat(local_rot),
        betas=betas,
        text="",
        source="real",
        meta=meta,
    )


__all__ = ["SMPLH_MEAN_PELVIS", "load_amass_npz", "load_omomo_joblib", "omomo_record_from_dict"]
