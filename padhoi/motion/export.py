"""Motion records to files other tools read (``padhoi export``).

* ``npz`` — AMASS / SMPL-H style: ``poses (T, 66)`` axis-angle of the 22 SMPL joints in SMPL's *native* axes
  (root orientation against a Z-up world, as AMASS), ``trans (T, 3)`` (SMPL's translation: pelvis − rest pelvis of
  the body), ``betas``, ``gender``, ``mocap_framerate``; plus ``padhoi_body_model`` and ``padhoi_rest_pelvis``. The
  exact inverse of padhoi's AMASS loader (``padhoi.motion.smpl_param_loaders.load_amass_npz``): a record exported and
  read back has the same pelvis and rotations. Conversion (``padhoi.body.smplx_backend``, ``A =
  NATIVE_FROM_CANONICAL``): ``R_native_root = root_rot · Aᵀ``, ``R_native_local = A · local_rot · Aᵀ``. With the
  default anny body the rotations are padhoi's SMPL-22 *layout* on anny's skeleton, not parameters fitted to an
  SMPL body: ``padhoi_body_model`` says which body made them.
* ``bvh`` — the 22 SMPL joints (+ the two hand joints as end sites) as a BVH skeleton in Y-up axes (x → x, z → y,
  y → −z; centimetres), ``ZXY`` Euler channels; the root carries the pelvis position. Rest pose = padhoi's canonical
  T-pose (identity rotations), bone offsets read off the record (``R_parentᵀ (p_j − p_parent)``, averaged over
  frames: a rigid skeleton has one), so the file's forward kinematics reproduces the record's joints (checked with
  ``bvhio`` in the tests; the error is the record's own non-rigidity).
* ``glb`` — binary glTF 2.0: the 24 SMPL joints as a node hierarchy (Y-up, metres; rest translations = the BVH
  offsets, rest rotations identity) with one animation: the root's translation and every joint's rotation per frame
  (linear; quaternions xyzw). Opens in Blender / three.js / ``pygltflib`` (the tests read it back to the record's
  joints).
* ``humanml3d`` — ``.npy`` of HumanML3D-style features ``(T − 1, 263)`` at HumanML3D's 20 fps (the record resampled;
  layout and inverse: ``padhoi.motion.humanml3d``); the rotation block holds padhoi's local rotations (HumanML3D:
  its own IK), so text-to-motion code that reads joints (``recover_from_ric``) gets ours.
* ``csv`` — one row per frame: ``frame``, ``time_s``, the 24 joints ``j<k>_<name>_{x,y,z}`` (m, world, Z-up), the
  object ``obj_{x,y,z}`` (m) and ``obj_q{w,x,y,z}``, ``contact_left``, ``contact_right`` (0/1); columns a record lacks
  are left out. Plain text, ``%.6f``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from padhoi.body.constants import SMPL_JOINT_NAMES, SMPL_PARENTS
from padhoi.body.smplx_backend import NATIVE_FROM_CANONICAL
from padhoi.geometry import rotations as rot
from padhoi.motion.record import MotionRecord, MotionRecordError
from padhoi.motion.smpl_param_loaders import SMPLH_MEAN_PELVIS

FORMATS = ("npz", "bvh", "glb", "humanml3d", "csv")
HUMANML3D_FPS = 20.0
BVH_FROM_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # Z-up world -> Y-up BVH axes
BVH_UNITS = 100.0  # centimetres per metre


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


def _global_rotations(rec: MotionRecord) -> np.ndarray:
    """``(T, 22, 3, 3)`` world rotations of the 22 SMPL joints (canonical rest frame = identity)."""
    from padhoi.dataset.features import global_rotations

    return global_rotations(
        rot.quat_to_matrix(rec.root_rot.astype(np.float64)),
        rot.quat_to_matrix(rec.local_rot.astype(np.float64)),
    )


def rest_offsets(rec: MotionRecord) -> np.ndarray:
    """``(24, 3)`` each joint's offset from its parent (m, canonical rest frame), averaged over the frames
    (``padhoi.body.kinematic.bone_offsets``)."""
    import torch

    from padhoi.body.kinematic import bone_offsets

    rest = bone_offsets(
        torch.from_numpy(rec.joints.astype(np.float64)), torch.from_numpy(_global_rotations(rec))
    )
    rest = rest.numpy()  # (24, 3) rest joints; a joint's offset = its rest position minus its parent's
    return np.concatenate([np.zeros((1, 3)), rest[1:] - rest[list(SMPL_PARENTS[1:])]], 0)


def bvh_text(rec: MotionRecord) -> str:
    """The BVH file of an smpl22 record with rotations and joints (module docstring)."""
    from scipy.spatial.transform import Rotation

    offsets_m, mats = _skeleton_rotations(rec, "bvh")
    w = BVH_FROM_WORLD
    offsets = offsets_m * BVH_UNITS
    children = _children()
    lines, order = ["HIERARCHY"], []  # order: joints as the hierarchy lists them = the MOTION columns' order

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        if j >= 22:  # the hand joints: end sites of the wrists
            lines.extend(
                [
                    f"{pad}End Site",
                    f"{pad}{{",
                    f"{pad}  OFFSET " + " ".join(f"{v:.6f}" for v in offsets[j]),
                    f"{pad}}}",
                ]
            )
            return
        order.append(j)
        head = "ROOT" if j == 0 else "JOINT"
        lines.extend([f"{pad}{head} {SMPL_JOINT_NAMES[j]}", f"{pad}{{"])
        lines.append(f"{pad}  OFFSET " + " ".join(f"{v:.6f}" for v in offsets[j]))
        chans = (
            "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            if j == 0
            else "3 Zrotation Xrotation Yrotation"
        )
        lines.append(f"{pad}  CHANNELS {chans}")
        for c in children[j]:
            emit(c, depth + 1)
        lines.append(f"{pad}}}")

    emit(0, 0)
    t = rec.num_frames
    euler = (
        Rotation.from_matrix(mats[:, order].reshape(-1, 3, 3)).as_euler("ZXY", degrees=True).reshape(t, -1)
    )
    pelvis = (rec.joints[:, 0].astype(np.float64) @ w.T) * BVH_UNITS
    lines += ["MOTION", f"Frames: {t}", f"Frame Time: {1.0 / rec.fps:.8f}"]
    lines += [" ".join(f"{v:.6f}" for v in np.concatenate([pelvis[i], euler[i]])) for i in range(t)]
    return "\n".join(lines) + "\n"


def _children() -> dict[int, list[int]]:
    """Children of each of the 24 SMPL joints, in joint order."""
    out: dict[int, list[int]] = {j: [] for j in range(24)}
    for j in range(1, 24):
        out[SMPL_PARENTS[j]].append(j)
    return out


def _skeleton_rotations(rec: MotionRecord, fmt: str) -> tuple[np.ndarray, np.ndarray]:
    """Y-up rest offsets ``(24, 3)`` (m) and local rotations ``(T, 22, 3, 3)`` of a record (checked for ``fmt``)."""
    if rec.skeleton != "smpl22" or not rec.has_rotations or rec.joints is None:
        raise MotionRecordError(
            f"MotionRecord {rec.name!r}: {fmt} export needs an smpl22 record with rotations and joints; "
            "export joints-only records as csv"
        )
    w = BVH_FROM_WORLD
    root = w @ rot.quat_to_matrix(rec.root_rot.astype(np.float64)) @ w.T
    local = w @ rot.quat_to_matrix(rec.local_rot.astype(np.float64)) @ w.T
    return rest_offsets(rec) @ w.T, np.concatenate([root[:, None], local], 1)


def glb_bytes(rec: MotionRecord) -> bytes:
    """The binary glTF of an smpl22 record with rotations and joints (module docstring)."""
    import json
    import struct

    offsets, mats = _skeleton_rotations(rec, "glb")
    t = rec.num_frames
    pelvis = rec.joints[:, 0].astype(np.float64) @ BVH_FROM_WORLD.T
    quats = rot.matrix_to_quat(mats)[..., [1, 2, 3, 0]]  # wxyz -> glTF's xyzw
    blobs = [np.arange(t, dtype=np.float32) / np.float32(rec.fps), pelvis.astype(np.float32)]
    blobs += [quats[:, j].astype(np.float32) for j in range(22)]
    views, accessors, data, offset = [], [], b"", 0
    for i, blob in enumerate(blobs):
        raw = np.ascontiguousarray(blob).tobytes()
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(raw)})
        kind = "SCALAR" if blob.ndim == 1 else {3: "VEC3", 4: "VEC4"}[blob.shape[1]]
        acc = {"bufferView": i, "componentType": 5126, "count": t, "type": kind}
        if i == 0:  # animation inputs need their range
            acc.update(min=[float(blob.min())], max=[float(blob.max())])
        accessors.append(acc)
        data += raw
        offset += len(raw)
    children = _children()
    nodes = []
    for j in range(24):
        node: dict = {
            "name": SMPL_JOINT_NAMES[j],
            "translation": [float(v) for v in (pelvis[0] if j == 0 else offsets[j])],
        }
        if children[j]:
            node["children"] = children[j]
        nodes.append(node)
    channels = [{"sampler": 0, "target": {"node": 0, "path": "translation"}}]
    samplers = [{"input": 0, "output": 1, "interpolation": "LINEAR"}]
    for j in range(22):
        samplers.append({"input": 0, "output": 2 + j, "interpolation": "LINEAR"})
        channels.append({"sampler": 1 + j, "target": {"node": j, "path": "rotation"}})
    doc = {
        "asset": {"version": "2.0", "generator": "padhoi export"},
        "scene": 0,
        "scenes": [{"nodes": [0], "name": rec.name}],
        "nodes": nodes,
        "buffers": [{"byteLength": len(data)}],
        "bufferViews": views,
        "accessors": accessors,
        "animations": [{"name": rec.name, "channels": channels, "samplers": samplers}],
    }
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    data += b"\0" * (-len(data) % 4)
    total = 12 + 8 + len(js) + 8 + len(data)
    return (
        struct.pack("<4sII", b"glTF", 2, total)
        + struct.pack("<I4s", len(js), b"JSON")
        + js
        + struct.pack("<I4s", len(data), b"BIN\0")
        + data
    )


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
    if fmt == "bvh":
        out.write_text(bvh_text(rec))
        return out
    if fmt == "glb":
        out.write_bytes(glb_bytes(rec))
        return out
    if fmt == "humanml3d":
        from padhoi.motion.humanml3d import humanml3d_features

        if rec.joints is None:
            raise MotionRecordError(f"MotionRecord {rec.name!r}: humanml3d export needs joints")
        r20 = rec.resample(HUMANML3D_FPS)
        local = None if not r20.has_rotations else rot.quat_to_matrix(r20.local_rot.astype(np.float64))
        np.save(out, humanml3d_features(r20.joints, local).astype(np.float32))
        return out
    cols, values = csv_columns(rec)
    with out.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(cols)
        integer = {i for i, c in enumerate(cols) if c == "frame" or c.startswith("contact_")}
        for row in values:
            writer.writerow([f"{int(v)}" if i in integer else f"{v:.6f}" for i, v in enumerate(row)])
    return out


__all__ = [
    "FORMATS",
    "bvh_text",
    "glb_bytes",
    "csv_columns",
    "export_record",
    "rest_offsets",
    "to_amass_arrays",
]
