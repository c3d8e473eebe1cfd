"""Motion records to files other tools read (``padhoi export``).

* ``npz`` — AMASS / SMPL-H style: ``poses (T, 66)`` axis-angle of the 22 SMPL joints in SMPL's *native* axes
  (root orientation against a Z-up world, as AMASS), ``trans (T, 3)`` (SMPL's translation: pelvis − rest pelvis of
  the body), ``betas``, ``gender``, ``mocap_framerate``; plus ``padhoi_body_model`` and ``padhoi_rest_pelvis``. The
  exact inverse of padhoi's AMASS loader (``padhoi.motion.smpl_param_loaders.load_amass_npz``): a record exported and
  read back has the same pelvis and rotations. Conversion (``padhoi.body.smplx_backend``, ``A =
  NATIVE_FROM_CANONICAL``): ``R_native_root = root_rot · Aᵀ``, ``R_native_local = A · local_rot · Aᵀ``. With the
  default anny body the rotations are padhoi's SMPL-22 *layout* on anny's skeleton, not parameters fitted to an
  SMPL body: ``padhoi_body_model`` says which body made them.
* ``csv`` — one row per frame: ``frame``, ``time_s``, the 24 joints ``j<k>_<name>_{x,y,z}`` (m, world, Z-up), the
  object ``obj_{x,y,z}`` (m) and ``obj_q{w,x,y,z}``, ``contact_left``, ``contact_right`` (0/1); columns a record lacks
  are left out. Plain text, ``%.6f``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from padhoi.body.constants import SMPL_JOINT_NAMES
from padhoi.body.smplx_backend import NATIVE_FROM_CANONICAL
from padhoi.geometry import rotations as rot
from padhoi.motion.record import MotionRecord, MotionRecordError
from padhoi.motion.smpl_param_loaders import SMPLH_MEAN_PELVIS

FORMATS = ("npz", "csv")


def to_amass_arrays(rec: MotionRecord, rest_pelvis: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The AMASS-style arrays of an smpl22 record with rotations. ``rest_pelvis`` (3,): the body's rest pelvis in
    SMPL's native frame (default: the mean SMPL-H body's, what the AMASS loader assumes without a body)."""
    if rec.skeleton != "smpl22" or not rec.has_rotations:
        raise MotionRecordError(
            f"MotionRecord {rec.name!r}: npz export needs an smpl22 record with rotations (got {rec.skeleton}, "
            f"rotations={'yes' if rec.has_rotations else 'no'}); export joints-only records as csv"
        )
    a = NATIVE_FROM_CANONICAL
    root = rot.quat_to_matrix(rec.root_rot.astype(np.float64)) @ a.T
    local = a @ rot.quat_to_matrix(rec.local_rot.astype(np.float64)) @ a.T
    poses = np.concatenate(
        [rot.matrix_to_axis_angle(root), rot.matrix_to_axis_angle(local).reshape(len(root), -1)], axis=1
    )
    pelvis = SMPLH_MEAN_PELVIS if rest_pelvis is None else np.asarray(rest_pelvis, np.float64)
    return {
        "poses": poses.astype(np.float64),
        "trans": (rec.root_trans.astype(np.float64) - pelvis).astype(np.float64),
        "betas": np.zeros(16) if rec.betas is None else np.asarray(rec.betas, np.float64),
        "gender": np.array(str(rec.meta.get("gender", "neutral"))),
        "mocap_framerate": np.array(float(rec.fps)),
        "padhoi_body_model": np.array(str(rec.meta.get("betas_model") or rec.meta.get("body", "anny"))),
        "padhoi_rest_pelvis": pelvis,
    }


def csv_columns(rec: MotionRecord) -> tuple[list[str], np.ndarray]:
    """Header and ``(T, C)`` values of the csv export."""
    t = rec.num_frames
    cols, blocks = ["frame", "time_s"], [np.arange(t)[:, None], (np.arange(t) / rec.fps)[:, None]]
    if rec.joints is not None:
        names = SMPL_JOINT_NAMES if rec.joints.shape[1] == len(SMPL_JOINT_NAMES) else None
        for k in range(rec.joints.shape[1]):
            label = f"j{k}_{names[k]}" if names else f"j{k}"
            cols += [f"{label}_{ax}" for ax in "xyz"]
        blocks.append(rec.joints.reshape(t, -1))
    if rec.obj_trans is not None:
        cols += ["obj_x", "obj_y", "obj_z"]
        blocks.append(rec.obj_trans)
    if rec.obj_rot is not None:
        cols += ["obj_qw", "obj_qx", "obj_qy", "obj_qz"]
        blocks.append(rec.obj_rot)
    if rec.contacts is not None:
        cols += ["contact_left", "contact_right"]
        blocks.append(rec.contacts.astype(np.float64))
    return cols, np.concatenate([np.asarray(b, np.float64) for b in blocks], axis=1)


def export_record(
    rec: MotionRecord, fmt: str, out: str | Path, rest_pelvis: np.ndarray | None = None
) -> Path:
    """Write ``rec`` as ``fmt`` (``FORMATS``) to ``out`` (a file path; parents created); returns the path."""
    if fmt not in FORMATS:
        raise ValueError(f"--format {fmt!r}: use one of {', '.join(FORMATS)}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "npz":
        np.savez(out, **to_amass_arrays(rec, rest_pelvis))
        return out
    cols, values = csv_columns(rec)
    with out.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(cols)
        integer = {i for i, c in enumerate(cols) if c == "frame" or c.startswith("contact_")}
        for row in values:
            writer.writerow([f"{int(v)}" if i in integer else f"{v:.6f}" for i, v in enumerate(row)])
    return out


__all__ = ["FORMATS", "csv_columns", "export_record", "to_amass_arrays"]
