"""Simulator episode record (D_phys, the ``rollouts`` artifact) and its on-disk format.

One :class:`EpisodeRecord` is one simulated episode sampled at the control rate (30 Hz).
All per-frame arrays share the leading time axis ``T``; world frame, Z-up, metres, seconds,
quaternions wxyz, per-hand arrays ordered ``[left, right]`` (ARCHITECTURE.md).

On disk (``write_episodes(path, episodes)``) a folder holds

* ``chunk_<prefix><nnnnn>.npz`` -- frames of up to ``episodes_per_chunk`` episodes concatenated
  along time (``body_pos (ΣT,15,3)``, ``body_quat (ΣT,15,4)``, ``body_linvel``, ``body_angvel``,
  ``actions (ΣT,A)``, ``obj_pos (ΣT,3)``, ``obj_quat (ΣT,4)``, ``contacts (ΣT,2) bool``), plus
  ``episode_ends (E,) int64`` (exclusive end frame of each episode, diffusion_policy style) and
  ``meta_json`` (a 0-d unicode array: JSON list with one dict of per-episode fields per episode).
* ``index.json`` -- ``{"format": "padhoi.sim.episodes", "version": 1, "chunks": [{file,
  episodes, frames}], "episodes": E, "frames": ΣT}``, rewritten after every chunk.

Several writers may share one folder when each uses its own ``prefix`` (one writer per chunk
file); ``read_episodes`` reads every ``chunk_*.npz`` in sorted order.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from padhoi.body.constants import HUMANOID_BODY_NAMES

NUM_BODIES = len(HUMANOID_BODY_NAMES)
FORMAT_NAME = "padhoi.sim.episodes"
FORMAT_VERSION = 1
FRAME_FIELDS: tuple[str, ...] = (
    "body_pos",
    "body_quat",
    "body_linvel",
    "body_angvel",
    "actions",
    "obj_pos",
    "obj_quat",
    "contacts",
)
_FRAME_SHAPES: dict[str, tuple[int | None, ...]] = {
    "body_pos": (NUM_BODIES, 3),
    "body_quat": (NUM_BODIES, 4),
    "body_linvel": (NUM_BODIES, 3),
    "body_angvel": (NUM_BODIES, 3),
    "actions": (None,),
    "obj_pos": (3,),
    "obj_quat": (4,),
    "contacts": (2,),
}
META_FIELDS: tuple[str, ...] = (
    "task",
    "object_id",
    "text",
    "success",
    "fell",
    "seed",
    "figures",
    "object_params",
    "goal",
    "fps",
)


@dataclass
class EpisodeRecord:
    """One simulated episode at 30 Hz (world frame, Z-up, wxyz).

    Per frame: ``body_pos (T,15,3)`` m, ``body_quat (T,15,4)``, ``body_linvel (T,15,3)`` m/s,
    ``body_angvel (T,15,3)`` rad/s (all world frame, body order = ``HUMANOID_BODY_NAMES``),
    ``actions (T,A)`` (normalised PD-target offsets the policy emitted at that frame),
    ``obj_pos (T,3)``, ``obj_quat (T,4)`` (object-frame origin = AABB centre),
    ``contacts (T,2)`` bool ``[left, right]`` hand–object contact read from MuJoCo contacts.
    Per episode: ``task`` ("carry"|"sit"|"climb"), ``object_id``, ``text`` prompt, ``success``,
    ``fell``, ``seed``, ``figures`` (scalar quality figures, e.g. return), ``object_params``
    (``mass_kg``, ``friction``, ``extents``, ``family``, ``fixed``, ``primitives``),
    ``goal (3,)`` world target (carry: box goal centre; sit: seat target; climb: standing target), ``fps``.
    """

    body_pos: np.ndarray
    body_quat: np.ndarray
    body_linvel: np.ndarray
    body_angvel: np.ndarray
    actions: np.ndarray
    obj_pos: np.ndarray
    obj_quat: np.ndarray
    contacts: np.ndarray
    task: str
    object_id: str
    text: str = ""
    success: bool = False
    fell: bool = False
    seed: int = 0
    figures: dict[str, float] = field(default_factory=dict)
    object_params: dict[str, Any] = field(default_factory=dict)
    goal: np.ndarray = field(default_factory=lambda: np.zeros(3))
    fps: float = 30.0

    def __post_init__(self) -> None:
        self.body_pos = np.asarray(self.body_pos, np.float32)
        self.body_quat = np.asarray(self.body_quat, np.float32)
        self.body_linvel = np.asarray(self.body_linvel, np.float32)
        self.body_angvel = np.asarray(self.body_angvel, np.float32)
        self.actions = np.asarray(self.actions, np.float32)
        self.obj_pos = np.asarray(self.obj_pos, np.float32)
        self.obj_quat = np.asarray(self.obj_quat, np.float32)
        self.contacts = np.asarray(self.contacts, bool)
        self.goal = np.asarray(self.goal, np.float64).reshape(3)
        self.validate()

    @property
    def num_frames(self) -> int:
        return int(self.body_pos.shape[0])

    def validate(self) -> None:
        """Raise ``ValueError`` naming the field when a shape disagrees with the contract."""
        t = self.body_pos.shape[0] if self.body_pos.ndim else -1
        if t < 1:
            raise ValueError(
                f"EpisodeRecord.body_pos must be (T,15,3) with T >= 1, got {self.body_pos.shape}"
            )
        for name, tail in _FRAME_SHAPES.items():
            arr = getattr(self, name)
            ok = (
                arr.ndim == 1 + len(tail)
                and arr.shape[0] == t
                and all(want is None or got == want for got, want in zip(arr.shape[1:], tail, strict=False))
            )
            if not ok:
                want = "(T," + ",".join("A" if w is None else str(w) for w in tail) + ")"
                raise ValueError(f"EpisodeRecord.{name} must be {want} with T={t}, got {arr.shape}")
        from padhoi.sim.tasks import check_task_name

        check_task_name(self.task, "EpisodeRecord.task")

    def meta(self) -> dict[str, Any]:
        """JSON-serialisable per-episode fields."""
        return {
            "task": self.task,
            "object_id": str(self.object_id),
            "text": self.text,
            "success": bool(self.success),
            "fell": bool(self.fell),
            "seed": int(self.seed),
            "figures": {k: float(v) for k, v in self.figures.items()},
            "object_params": _jsonable(self.object_params),
            "goal": [float(x) for x in self.goal],
            "fps": float(self.fps),
            "num_frames": self.num_frames,
        }


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


def _atomic_write_bytes(target: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".tmp_", suffix=target.suffix)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; chunk files are shared data
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _write_chunk(file: Path, episodes: list[EpisodeRecord]) -> int:
    dims = {e.actions.shape[1] for e in episodes}
    if len(dims) != 1:
        raise ValueError(f"all episodes of a chunk must share the action dimension A, got {sorted(dims)}")
    arrays = {name: np.concatenate([getattr(e, name) for e in episodes], 0) for name in FRAME_FIELDS}
    arrays["episode_ends"] = np.cumsum([e.num_frames for e in episodes]).astype(np.int64)
    arrays["meta_json"] = np.array(json.dumps([e.meta() for e in episodes]))

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    _atomic_write_bytes(file, write)
    return int(arrays["episode_ends"][-1])


def _rewrite_index(folder: Path) -> dict[str, Any]:
    chunks = []
    for f in sorted(folder.glob("chunk_*.npz")):
        with np.load(f) as z:
            ends = z["episode_ends"]
        chunks.append(
            {"file": f.name, "episodes": int(len(ends)), "frames": int(ends[-1]) if len(ends) else 0}
        )
    index = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "chunks": chunks,
        "episodes": sum(c["episodes"] for c in chunks),
        "frames": sum(c["frames"] for c in chunks),
    }
    _atomic_write_bytes(folder / "index.json", lambda tmp: Path(tmp).write_text(json.dumps(index, indent=1)))
    return index


class EpisodeWriter:
    """Buffers episodes and writes a chunk file every ``episodes_per_chunk`` episodes.

    Use one writer (one ``prefix``) per process; call :meth:`close` (or use as a context manager)
    to flush the last partial chunk and refresh ``index.json``.
    """

    def __init__(self, path: str | Path, episodes_per_chunk: int = 64, prefix: str = "") -> None:
        if episodes_per_chunk < 1:
            raise ValueError(f"episodes_per_chunk must be >= 1, got {episodes_per_chunk}")
        if prefix and not prefix.replace("_", "").replace("-", "").isalnum():
            raise ValueError(f"prefix must be alphanumeric (with _ or -), got {prefix!r}")
        self.folder = Path(path)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.episodes_per_chunk = episodes_per_chunk
        self.prefix = f"{prefix}_" if prefix else ""
        self._buffer: list[EpisodeRecord] = []
        self._next_chunk = len(list(self.folder.glob(f"chunk_{self.prefix}[0-9]*.npz")))
        self.episodes_written = 0
        self.frames_written = 0

    def add(self, episode: EpisodeRecord) -> None:
        if not isinstance(episode, EpisodeRecord):
            raise TypeError(f"EpisodeWriter.add expects an EpisodeRecord, got {type(episode).__name__}")
        self._buffer.append(episode)
        if len(self._buffer) >= self.episodes_per_chunk:
            self.flush()

    def flush(self) -> None:
        if not self._buffer:
            return
        file = self.folder / f"chunk_{self.prefix}{self._next_chunk:05d}.npz"
        self.frames_written += _write_chunk(file, self._buffer)
        self.episodes_written += len(self._buffer)
        self._next_chunk += 1
        self._buffer = []
        _rewrite_index(self.folder)

    def close(self) -> None:
        self.flush()
        _rewrite_index(self.folder)

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_episodes(
    path: str | Path, episodes: Iterable[EpisodeRecord], episodes_per_chunk: int = 64, prefix: str = ""
) -> dict[str, Any]:
    """Write episodes into folder ``path`` (created); returns the ``index.json`` content."""
    with EpisodeWriter(path, episodes_per_chunk=episodes_per_chunk, prefix=prefix) as writer:
        for e in episodes:
            writer.add(e)
    return json.loads((Path(path) / "index.json").read_text())


def _chunk_files(path: Path) -> list[Path]:
    if not path.exists():
        raise FileNotFoundError(f"episode folder {path} does not exist (write it with write_episodes)")
    if path.is_file() and path.suffix == ".npz":
        return [path]
    files = sorted(path.glob("chunk_*.npz"))
    if not files:
        raise FileNotFoundError(
            f"no chunk_*.npz episode files in {path}; is this a rollouts artifact folder?"
        )
    return files


def iter_episodes(path: str | Path) -> Iterator[EpisodeRecord]:
    """Yield episodes chunk by chunk (memory: one chunk at a time). ``path``: folder or one chunk file."""
    for file in _chunk_files(Path(path)):
        with np.load(file) as z:
            missing = [k for k in (*FRAME_FIELDS, "episode_ends", "meta_json") if k not in z.files]
            if missing:
                raise ValueError(f"{file} lacks arrays {missing}; not a padhoi episode chunk")
            arrays = {k: z[k] for k in FRAME_FIELDS}
            ends = z["episode_ends"]
            metas = json.loads(str(z["meta_json"]))
        if len(metas) != len(ends):
            raise ValueError(f"{file}: {len(metas)} metadata entries but {len(ends)} episode_ends")
        start = 0
        for end, meta in zip(ends, metas, strict=False):
            sl = slice(start, int(end))
            yield EpisodeRecord(
                **{k: v[sl] for k, v in arrays.items()},
                task=meta["task"],
                object_id=meta["object_id"],
                text=meta.get("text", ""),
                success=bool(meta.get("success", False)),
                fell=bool(meta.get("fell", False)),
                seed=int(meta.get("seed", 0)),
                figures=dict(meta.get("figures", {})),
                object_params=dict(meta.get("object_params", {})),
                goal=np.asarray(meta.get("goal", [0.0, 0.0, 0.0])),
                fps=float(meta.get("fps", 30.0)),
            )
            start = int(end)


def read_episodes(path: str | Path) -> list[EpisodeRecord]:
    """Read every episode of a folder written by :func:`write_episodes` (sorted chunk order)."""
    return list(iter_episodes(path))


def read_episode(path: str | Path, index: int) -> EpisodeRecord:
    """The ``index``-th episode (global order over chunks) without materialising the others."""
    if index < 0:
        raise ValueError(f"index must be >= 0, got {index}")
    seen = 0
    for file in _chunk_files(Path(path)):
        with np.load(file) as z:
            n = len(z["episode_ends"])
        if index < seen + n:
            for i, e in enumerate(iter_episodes(file)):
                if i == index - seen:
                    return e
        seen += n
    raise IndexError(f"episode index {index} out of range: {path} holds {seen} episodes")


__all__ = [
    "EpisodeRecord",
    "EpisodeWriter",
    "write_episodes",
    "read_episodes",
    "iter_episodes",
    "read_episode",
    "FRAME_FIELDS",
    "META_FIELDS",
]
