"""The one canonical motion record (ARCHITECTURE.md "Motion record") and its I/O.

Frames: Z-up world, metres, seconds; quaternions wxyz; per-hand arrays [left, right].

* ``skeleton="smpl22"``: ``local_rot (T, 21, 4)`` = SMPL joints 1..21 relative to their parent in
  padhoi's canonical body frame (identity = SMPL T-pose facing +X, left +Y; see
  ``padhoi.body.kinematic``); ``root_trans`` = world pelvis joint; ``joints (T, 24, 3)``.
* ``skeleton="humanoid15"``: ``local_rot (T, 14, 4)`` = humanoid bodies 1..14 relative to their
  parent (identity = humanoid rest pose); ``root_trans`` = world pelvis body origin; ``joints``,
  when present, are the 15 body origins ``(T, 15, 3)``.
* **Joints-only records** (e.g. the climbing mocap): ``root_rot``/``local_rot`` are None and
  ``joints (T, 24, 3)`` is required. Consumers needing rotations (retargeter pairs, diffusion
  rotation channels) must skip them (``has_rotations`` is False) or fit rotations first; joint-
  position consumers (metrics, viz, contact labelling) use them as is.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from padhoi.body.constants import SMPL_MIRROR
from padhoi.geometry import rotations as rot

SKELETON_NUM_LOCAL = {"smpl22": 21, "humanoid15": 14}
SKELETON_NUM_JOINTS = {"smpl22": 24, "humanoid15": 15}
HUMANOID_MIRROR: tuple[int, ...] = (0, 1, 2, 6, 7, 8, 3, 4, 5, 12, 13, 14, 9, 10, 11)
_ARRAY_FIELDS = ("root_trans", "root_rot", "local_rot", "betas", "joints", "obj_trans", "obj_rot", "contacts")
_PER_FRAME = ("root_trans", "root_rot", "local_rot", "joints", "obj_trans", "obj_rot", "contacts")


class MotionRecordError(ValueError):
    """A motion record (or file) does not match the documented layout."""


@dataclass
class MotionRecord:
    """One motion clip; see the module docstring for frames and skeleton conventions."""

    name: str
    fps: float
    skeleton: str
    root_trans: np.ndarray  # (T, 3) float32
    root_rot: np.ndarray | None = None  # (T, 4) wxyz
    local_rot: np.ndarray | None = None  # (T, J, 4) wxyz
    betas: np.ndarray | None = None  # (B,) shape coefficients of the body model the record was made with
    joints: np.ndarray | None = None  # (T, 24, 3) (humanoid15: (T, 15, 3)) world joint positions
    obj_id: str | None = None
    obj_trans: np.ndarray | None = None  # (T, 3) world object-frame origin
    obj_rot: np.ndarray | None = None  # (T, 4) wxyz
    contacts: np.ndarray | None = None  # (T, 2) bool [left, right]
    text: str = ""
    task: str = ""
    source: str = "real"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    # ------------------------------------------------------------------ validation
    def _err(self, msg: str) -> MotionRecordError:
        return MotionRecordError(f"MotionRecord {self.name!r}: {msg}")

    def validate(self) -> None:
        """Coerce dtypes (float32 / bool) and check every shape; raises ``MotionRecordError``."""
        if not isinstance(self.name, str) or not self.name:
            raise MotionRecordError("MotionRecord.name must be a non-empty string")
        if self.skeleton not in SKELETON_NUM_LOCAL:
            raise self._err(f"skeleton={self.skeleton!r}; use one of {sorted(SKELETON_NUM_LOCAL)}")
        if self.source not in ("real", "sim"):
            raise self._err(f"source={self.source!r}; use 'real' or 'sim'")
        try:
            self.fps = float(self.fps)
        except (TypeError, ValueError) as exc:
            raise self._err(f"fps={self.fps!r} is not a number") from exc
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise self._err(f"fps={self.fps} must be a positive number of frames per second")
        for f in _ARRAY_FIELDS:
            v = getattr(self, f)
            if v is None:
                continue
            arr = np.asarray(v)
            if f == "contacts":
                arr = arr.astype(bool)
            else:
                if not np.issubdtype(arr.dtype, np.number):
                    raise self._err(f"{f} has dtype {arr.dtype}; expected numbers")
                arr = arr.astype(np.float32)
                if not np.all(np.isfinite(arr)):
                    raise self._err(f"{f} contains NaN/inf values")
            setattr(self, f, arr)
        t = self.root_trans.shape[0] if self.root_trans.ndim == 2 else -1
        if self.root_trans.ndim != 2 or self.root_trans.shape[1] != 3 or t < 1:
            raise self._err(f"root_trans must be (T, 3) with T >= 1, got {self.root_trans.shape}")
        nl, nj = SKELETON_NUM_LOCAL[self.skeleton], SKELETON_NUM_JOINTS[self.skeleton]
        expect = {
            "root_rot": (t, 4),
            "local_rot": (t, nl, 4),
            "joints": (t, nj, 3),
            "obj_trans": (t, 3),
            "obj_rot": (t, 4),
            "contacts": (t, 2),
        }
        for f, shape in expect.items():
            v = getattr(self, f)
            if v is not None and v.shape != shape:
                raise self._err(f"{f} has shape {v.shape}; expected {shape} ({self.skeleton}, T={t})")
        if (self.root_rot is None) != (self.local_rot is None):
            raise self._err(
                "root_rot and local_rot must be given together (or both None for a joints-only record)"
            )
        if self.root_rot is None and self.joints is None:
            raise self._err("needs rotations (root_rot + local_rot) or joints; got neither")
        for f in ("root_rot", "local_rot", "obj_rot"):
            v = getattr(self, f)
            if v is not None:
                n = np.linalg.norm(v, axis=-1)
                if np.any(np.abs(n - 1.0) > 1e-2):
                    raise self._err(
                        f"{f} holds non-unit quaternions (|q| in [{n.min():.3f}, {n.max():.3f}]); normalise them (wxyz)"
                    )
                setattr(self, f, (v / n[..., None]).astype(np.float32))
        if (self.obj_trans is None) != (self.obj_rot is None):
            raise self._err("obj_trans and obj_rot must be given together")
        if self.betas is not None and self.betas.ndim != 1:
            raise self._err(f"betas must be 1-D (B,), got {self.betas.shape}")
        if not isinstance(self.meta, dict):
            raise self._err(f"meta must be a dict, got {type(self.meta).__name__}")

    # ------------------------------------------------------------------ properties
    @property
    def num_frames(self) -> int:
        return int(self.root_trans.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    @property
    def has_rotations(self) -> bool:
        return self.root_rot is not None

    @property
    def has_object(self) -> bool:
        return self.obj_trans is not None

    def replace(self, **changes: Any) -> MotionRecord:
        """Copy with fields replaced (validated)."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ time operations
    def trim(self, start: int = 0, end: int | None = None) -> MotionRecord:
        """Frames ``[start, end)`` (python slice semantics, at least one frame must remain)."""
        sl = slice(start, end)
        idx = range(self.num_frames)[sl]
        if len(idx) == 0:
            raise self._err(f"trim({start}, {end}) leaves no frames (T={self.num_frames})")
        changes = {f: getattr(self, f)[sl] for f in _PER_FRAME if getattr(self, f) is not None}
        meta = dict(self.meta)
        meta["frame_offset"] = int(meta.get("frame_offset", 0)) + idx.start
        return self.replace(meta=meta, **changes)

    def windows(self, length: int, stride: int) -> list[MotionRecord]:
        """Windows of exactly ``length`` frames every ``stride`` frames; a shorter tail is dropped."""
        if length < 1 or stride < 1:
            raise self._err(f"windows(length={length}, stride={stride}): both must be >= 1")
        out = []
        for s in range(0, self.num_frames - length + 1, stride):
            w = self.trim(s, s + length)
            w.name = f"{self.name}@{s}"
            out.append(w)
        return out

    def resample(self, fps: float) -> MotionRecord:
        """Resample to ``fps`` over the same duration: linear for positions, slerp for rotations,
        nearest frame for contacts. The last new frame is at or before the last old frame."""
        if fps <= 0:
            raise self._err(f"resample(fps={fps}): fps must be > 0")
        if abs(fps - self.fps) < 1e-9 or self.num_frames == 1:
            return self.replace(fps=float(fps))
        n_new = int(np.floor(self.duration * fps + 1e-6)) + 1
        return self.sample_at(np.arange(n_new) / fps * self.fps, fps)

    def sample_at(self, frame_index: np.ndarray, fps: float) -> MotionRecord:
        """New record sampled at fractional source frame indices ``frame_index (N,)`` (clipped to
        [0, T-1]) and labelled ``fps``: lerp positions, slerp rotations, nearest contacts."""
        t_old = np.clip(np.asarray(frame_index, dtype=np.float64), 0.0, self.num_frames - 1)
        i0 = np.clip(np.floor(t_old).astype(int), 0, self.num_frames - 1)
        i1 = np.clip(i0 + 1, 0, self.num_frames - 1)
        a = (t_old - i0).astype(np.float32)

        def lerp(x):
            aa = a.reshape(-1, *([1] * (x.ndim - 1)))
            return x[i0] * (1 - aa) + x[i1] * aa

        def qslerp(q):
            aa = np.broadcast_to(a.reshape(-1, *([1] * (q.ndim - 2))), q[i0].shape[:-1])
            return rot.slerp(q[i0].astype(np.float64), q[i1].astype(np.float64), aa.astype(np.float64))

        changes: dict[str, Any] = {"fps": float(fps), "root_trans": lerp(self.root_trans)}
        for f in ("joints", "obj_trans"):
            if getattr(self, f) is not None:
                changes[f] = lerp(getattr(self, f))
        for f in ("root_rot", "local_rot", "obj_rot"):
            if getattr(self, f) is not None:
                changes[f] = qslerp(getattr(self, f))
        if self.contacts is not None:
            changes["contacts"] = self.contacts[np.where(a < 0.5, i0, i1)]
        return self.replace(**changes)

    # ------------------------------------------------------------------ space operations
    def transform_world(self, rotation: np.ndarray, translation: np.ndarray | None = None) -> MotionRecord:
        """Apply a rigid world change ``x' = rotation @ x + translation`` (body-local rotations unchanged)."""
        r = np.asarray(rotation, dtype=np.float64)
        tr = np.zeros(3) if translation is None else np.asarray(translation, dtype=np.float64)
        q = rot.matrix_to_quat(r)
        changes: dict[str, Any] = {"root_trans": self.root_trans @ r.T + tr}
        if self.joints is not None:
            changes["joints"] = self.joints @ r.T + tr
        if self.obj_trans is not None:
            changes["obj_trans"] = self.obj_trans @ r.T + tr
            changes["obj_rot"] = rot.quat_normalize(
                rot.quat_mul(np.broadcast_to(q, self.obj_rot.shape), self.obj_rot)
            )
        if self.root_rot is not None:
            changes["root_rot"] = rot.quat_normalize(
                rot.quat_mul(np.broadcast_to(q, self.root_rot.shape), self.root_rot)
            )
        return self.replace(**changes)

    def to_z_up(self, up_axis: str = "y") -> MotionRecord:
        """Re-express a world whose up axis is ``up_axis`` ("y" or "z") as Z-up: for "y" a point
        (x, y, z) -> (x, -z, y), i.e. the world is rotated +90° about X. Body-local rotations unchanged
        (the body frames must already follow the canonical convention)."""
        if up_axis == "z":
            return self
        if up_axis != "y":
            raise self._err(f"to_z_up(up_axis={up_axis!r}): use 'y' or 'z'")
        return self.transform_world(Y_UP_TO_Z_UP)

    def mirror(self) -> MotionRecord:
        """Left/right mirror (augmentation): reflect the world in the XZ plane (y -> -y) and swap
        left/right joints and hand contacts. Objects are reflected too (exact for symmetric ones)."""
        m = np.diag([1.0, -1.0, 1.0]).astype(np.float32)

        def mq(q):  # quaternion of M R M for the reflection y -> -y
            return q * np.array([1.0, -1.0, 1.0, -1.0], dtype=np.float32)

        changes: dict[str, Any] = {"root_trans": self.root_trans @ m}
        if self.skeleton == "smpl22":
            jm, lm = list(SMPL_MIRROR), [SMPL_MIRROR[j] - 1 for j in range(1, 22)]
        else:
            jm, lm = list(HUMANOID_MIRROR), [HUMANOID_MIRROR[j] - 1 for j in range(1, 15)]
        if self.joints is not None:
            changes["joints"] = (self.joints @ m)[:, jm]
        if self.root_rot is not None:
            changes["root_rot"] = mq(self.root_rot)
            changes["local_rot"] = mq(self.local_rot)[:, lm]
        if self.obj_trans is not None:
            changes["obj_trans"] = self.obj_trans @ m
            changes["obj_rot"] = mq(self.obj_rot)
        if self.contacts is not None:
            changes["contacts"] = self.contacts[:, ::-1].copy()
        meta = dict(self.meta)
        meta["mirrored"] = not bool(meta.get("mirrored", False))
        return self.replace(name=f"{self.name}~mirror", meta=meta, **changes)

    # ------------------------------------------------------------------ kinematics helpers
    def fk_joints(self, body_model=None, betas=None) -> np.ndarray:
        """World joints from the rotations: smpl22 -> ``(T, 24, 3)`` via ``body_model``
        (``betas`` default: the record's, if their size fits the model); humanoid15 -> ``(T, 15, 3)``."""
        if not self.has_rotations:
            raise self._err("fk_joints needs rotations; this is a joints-only record")
        if self.skeleton == "humanoid15":
            from padhoi.body.humanoid import humanoid_fk

            pos, _ = humanoid_fk(
                self.root_trans.astype(np.float64),
                self.root_rot.astype(np.float64),
                self.local_rot.astype(np.float64),
            )
            return pos.astype(np.float32)
        if body_model is None:
            raise self._err("fk_joints for smpl22 needs a body_model (padhoi.body.kinematic.load_body_model)")
        import torch

        if betas is None and self.betas is not None and self.betas.shape[0] == body_model.num_betas:
            betas = self.betas
        b = None if betas is None else torch.as_tensor(np.asarray(betas), dtype=body_model.dtype)
        with torch.no_grad():
            out = body_model.forward(
                torch.as_tensor(self.root_trans),
                rot.quat_to_matrix(torch.as_tensor(self.root_rot, dtype=body_model.dtype)),
                rot.quat_to_matrix(torch.as_tensor(self.local_rot, dtype=body_model.dtype)),
                b,
            )
        return out.joints.numpy().astype(np.float32)


Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # +90° about X: y -> z

# ---------------------------------------------------------------------- plausibility at the file boundary
MAX_ABS_POSITION_M = 1000.0  # any |coordinate| at or above this is not a human motion in metres
MIN_FPS, MAX_FPS = 1.0, 1000.0  # frames per second
MIN_FRAME_DT_S, MAX_FRAME_DT_S = 1e-3, 1.0  # per-frame durations (DeepMimic), open interval
MAX_FRAMES = 1_000_000
MAX_DURATION_S = 3600.0


def check_plausible(
    where: str,
    *,
    fps: float | None = None,
    fps_field: str = "fps",
    frames: int | None = None,
    positions: dict[str, Any] | None = None,
    values: dict[str, Any] | None = None,
    frame_dt: np.ndarray | None = None,
    dt_field: str = "dt",
) -> None:
    """Refuse implausible motion data read from a file, before any expensive work (FK, resampling) on it.

    ``positions`` (field name -> array, metres) must be finite with every |coordinate| < ``MAX_ABS_POSITION_M``;
    ``values`` (other numeric fields) finite; ``fps`` in [``MIN_FPS``, ``MAX_FPS``]; ``frame_dt`` (s, per frame)
    in (``MIN_FRAME_DT_S``, ``MAX_FRAME_DT_S``); ``frames`` <= ``MAX_FRAMES`` and the clip <= ``MAX_DURATION_S``
    (from ``fps`` or the summed ``frame_dt``). Raises one-line ``MotionRecordError``: ``<where>: <field> ...``."""

    def err(msg: str) -> MotionRecordError:
        return MotionRecordError(f"{where}: {msg}")

    for kind, fields in (("position", positions or {}), ("value", values or {})):
        for name, v in fields.items():
            if v is None:
                continue
            a = np.asarray(v)
            if not np.issubdtype(a.dtype, np.number) and a.dtype != np.bool_:
                raise err(f"{name!r} has dtype {a.dtype}; expected numbers")
            if a.size and not np.all(np.isfinite(a)):
                raise err(f"{name!r} contains NaN/inf values")
            if kind == "position" and a.size:
                peak = float(np.abs(a).max())
                if peak >= MAX_ABS_POSITION_M:
                    raise err(
                        f"{name!r} has |position| up to {peak:.4g} m (limit {MAX_ABS_POSITION_M:g} m); "
                        "not metres (millimetres?) or corrupt"
                    )
    if fps is not None:
        f = float(fps)
        if not np.isfinite(f) or not MIN_FPS <= f <= MAX_FPS:
            raise err(f"{fps_field!r} is {f:g} frames/s, outside [{MIN_FPS:g}, {MAX_FPS:g}]")
    duration = None
    if frame_dt is not None and np.asarray(frame_dt).size:
        dt = np.asarray(frame_dt, dtype=np.float64)
        bad = ~np.isfinite(dt) | (dt <= MIN_FRAME_DT_S) | (dt >= MAX_FRAME_DT_S)
        if bad.any():
            i = int(np.argmax(bad))
            raise err(
                f"{dt_field} of frame {i} is {dt[i]!r} s, outside ({MIN_FRAME_DT_S:g}, {MAX_FRAME_DT_S:g}) s"
            )
        duration = float(dt.sum())
    if frames is not None:
        if frames > MAX_FRAMES:
            raise err(f"{frames} frames exceed the limit of {MAX_FRAMES} (frame count)")
        if duration is None and fps is not None:
            duration = (frames - 1) / float(fps)
    if duration is not None and duration > MAX_DURATION_S:
        raise err(f"duration {duration:.1f} s exceeds the limit of {MAX_DURATION_S:g} s")


def check_record_plausible(rec: MotionRecord, where: str) -> MotionRecord:
    """:func:`check_plausible` on a record's fields (for records read back from files); returns ``rec``."""
    check_plausible(
        where,
        fps=rec.fps,
        frames=rec.num_frames,
        positions={f: getattr(rec, f) for f in ("root_trans", "joints", "obj_trans")},
        values={f: getattr(rec, f) for f in ("root_rot", "local_rot", "obj_rot", "betas")},
    )
    return rec


# ---------------------------------------------------------------------- I/O
def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.@~-]+", "_", name)[:120]


def record_to_arrays(rec: MotionRecord) -> dict[str, np.ndarray]:
    """Flatten a record to npz-able arrays (scalars in a JSON string under ``header``)."""
    header = {
        "name": rec.name,
        "fps": rec.fps,
        "skeleton": rec.skeleton,
        "obj_id": rec.obj_id,
        "text": rec.text,
        "task": rec.task,
        "source": rec.source,
        "meta": rec.meta,
        "format": "padhoi.motion_record/1",
    }
    arrays = {f: getattr(rec, f) for f in _ARRAY_FIELDS if getattr(rec, f) is not None}
    arrays["header"] = np.array(json.dumps(header, default=_json_default))
    return arrays


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"meta value of type {type(o).__name__} is not JSON-serialisable")


def record_from_arrays(arrays, where: str = "<memory>") -> MotionRecord:
    if "header" not in arrays:
        raise MotionRecordError(f"{where}: not a padhoi motion record (no 'header' entry)")
    header = json.loads(str(arrays["header"]))
    kwargs = {f: np.asarray(arrays[f]) for f in _ARRAY_FIELDS if f in arrays}
    header.pop("format", None)
    try:
        return MotionRecord(**header, **kwargs)
    except TypeError as exc:
        raise MotionRecordError(f"{where}: unexpected record fields ({exc})") from exc


def write_records(directory: str | os.PathLike, records: list[MotionRecord]) -> list[Path]:
    """Write one ``NNNNN_<name>.npz`` per record into ``directory`` (created if missing; nothing is
    written outside it). Each file is written to a temporary name in the same folder and renamed."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, rec in enumerate(records):
        if not isinstance(rec, MotionRecord):
            raise TypeError(f"write_records: item {i} is {type(rec).__name__}, expected MotionRecord")
        rec.validate()
        final = d / f"{i:05d}_{_safe(rec.name)}.npz"
        fd, tmp = tempfile.mkstemp(prefix=".tmp_", suffix=".npz", dir=d)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **record_to_arrays(rec))
            os.chmod(tmp, 0o644)
            os.replace(tmp, final)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        paths.append(final)
    return paths


def read_records(directory: str | os.PathLike, names: list[str] | None = None) -> list[MotionRecord]:
    """Read every record written by ``write_records`` (file order), optionally only ``names``."""
    d = Path(directory)
    if not d.is_dir():
        raise FileNotFoundError(f"read_records: {d} is not a folder of motion records")
    out = []
    for p in sorted(d.glob("[0-9]*.npz")):
        try:
            with np.load(p, allow_pickle=False) as z:
                rec = check_record_plausible(
                    record_from_arrays({k: z[k] for k in z.files}, where=str(p)), str(p)
                )
        except MotionRecordError:
            raise
        except Exception as exc:
            raise MotionRecordError(f"{p}: unreadable motion record ({type(exc).__name__}: {exc})") from exc
        if names is None or rec.name in names:
            out.append(rec)
    return out


__all__ = [
    "MotionRecord",
    "MotionRecordError",
    "check_plausible",
    "check_record_plausible",
    "write_records",
    "read_records",
    "Y_UP_TO_Z_UP",
    "HUMANOID_MIRROR",
]
