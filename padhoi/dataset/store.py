"""Reading a built HOI dataset (the ``shards`` artifact) and checking it against its manifest.

Files of a dataset folder (written by ``padhoi.dataset.build.build_dataset``)::

    store.zarr/        episode store (storage.episodic), schema ``padhoi.hoi``, arrays
                       obj_trans (N,3) f32, obj_rot (N,3,3) f32, joints (N,24,3) f32,
                       rot6d (N,22,6) f32 (global joint rotations), root_trans (N,3) f32,
                       contacts (N,4) u8 [l_hand, r_hand, l_foot, r_foot]; meta/episode_ends
    episodes.parquet   one row per episode (columns: padhoi.dataset.build.EPISODE_COLUMNS)
    objects.npz        object_ids (M,) str, families (M,) str, splits (M,) str, bps (M,1024,3) f32
    texts.json         list of unique prompts; ``text_id`` indexes it
    stats.npz          mean (220,), std (220,) f32 over canonicalised training windows; n_frames
    splits.json        {"train": [episode], "val": [...], "test_unseen": [...], "unused": [...]}
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path

import numpy as np
import pyarrow as pa

from padhoi.dataset.features import FEATURE_DIM_WITH_CONTACTS, sequence_to_features
from storage.episodic import EpisodeStoreReader, StoreIntegrityError
from storage.tables import read_parquet

HOI_SCHEMA = "padhoi.hoi"
HOI_SCHEMA_VERSION = 1
STORE_DIR = "store.zarr"
EPISODES_FILE = "episodes.parquet"
OBJECTS_FILE = "objects.npz"
TEXTS_FILE = "texts.json"
STATS_FILE = "stats.npz"
SPLITS_FILE = "splits.json"
PER_FRAME_ARRAYS = ("obj_trans", "obj_rot", "joints", "rot6d", "root_trans", "contacts")


class DatasetError(RuntimeError):
    """A dataset folder is missing a file or disagrees with its own manifest."""


def window_starts(length: int, window: int, stride: int) -> list[int]:
    """Start frames of the windows cut from an episode of ``length`` frames: every ``stride``
    frames while a full window fits, plus one window ending at the last frame; an episode shorter
    than ``window`` gives one (padded) window at 0."""
    if length <= 0 or window <= 0 or stride <= 0:
        raise ValueError(f"window_starts: length={length}, window={window}, stride={stride} must be > 0")
    if length <= window:
        return [0]
    starts = list(range(0, length - window + 1, stride))
    if starts[-1] != length - window:
        starts.append(length - window)
    return starts


def frames_to_features(arrays: dict[str, np.ndarray]) -> np.ndarray:
    """Store arrays of some frames → world-frame features ``(n, 220)`` float32."""
    return sequence_to_features(
        arrays["joints"].astype(np.float32),
        arrays["rot6d"].astype(np.float32),
        arrays["obj_trans"].astype(np.float32),
        arrays["obj_rot"].astype(np.float32),
        arrays["contacts"].astype(np.float32),
    ).astype(np.float32)


class HOIDataStore:
    """A built dataset folder: episode store, manifest, objects, texts, stats, splits."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_dir():
            raise DatasetError(
                f"dataset folder {self.path} does not exist; run the shards stage "
                "(`padhoi run dataset`) or pass the artifact folder"
            )
        for f in (STORE_DIR, EPISODES_FILE, OBJECTS_FILE, TEXTS_FILE, STATS_FILE, SPLITS_FILE):
            if not (self.path / f).exists():
                raise DatasetError(f"{self.path}: {f} is missing; the dataset is incomplete — rebuild it")
        self.reader = EpisodeStoreReader(
            self.path / STORE_DIR, schema=HOI_SCHEMA, schema_version=HOI_SCHEMA_VERSION
        )

    # ---- tables
    @cached_property
    def episodes(self) -> pa.Table:
        return read_parquet(self.path / EPISODES_FILE)

    def episodes_frame(self):
        """The manifest as a pandas DataFrame."""
        return self.episodes.to_pandas()

    @cached_property
    def objects(self) -> dict[str, np.ndarray]:
        with np.load(self.path / OBJECTS_FILE, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}

    @cached_property
    def object_index(self) -> dict[str, int]:
        return {str(o): i for i, o in enumerate(self.objects["object_ids"])}

    @property
    def bps_basis(self) -> np.ndarray | None:
        """``(1024, 3)`` the BPS basis of the objects (basis + delta = surface point, object frame); None when the
        dataset was built without it."""
        basis = self.objects.get("bps_basis")
        return None if basis is None else np.asarray(basis, np.float32)

    def bps(self, object_id: str) -> np.ndarray:
        """``(1024, 3)`` float32 BPS of an object (object frame)."""
        if object_id not in self.object_index:
            raise KeyError(f"object {object_id!r} is not in {self.path / OBJECTS_FILE}")
        return self.objects["bps"][self.object_index[object_id]]

    def surface_points(self, object_id: str) -> np.ndarray:
        """``(1024, 3)`` float32 surface points of an object (BPS basis + its deltas, object frame, m); needs
        ``bps_basis``."""
        if self.bps_basis is None:
            raise KeyError(
                f"{self.path / OBJECTS_FILE} holds no bps_basis: the dataset has no surface points"
            )
        return self.bps_basis + self.bps(object_id)

    @cached_property
    def texts(self) -> list[str]:
        return list(json.loads((self.path / TEXTS_FILE).read_text()))

    @cached_property
    def splits(self) -> dict[str, list[int]]:
        return {k: list(map(int, v)) for k, v in json.loads((self.path / SPLITS_FILE).read_text()).items()}

    @cached_property
    def stats(self) -> tuple[np.ndarray, np.ndarray]:
        """``(mean, std)`` each ``(220,)`` float32, canonical frame, over training windows."""
        with np.load(self.path / STATS_FILE) as z:
            return z["mean"].astype(np.float32), z["std"].astype(np.float32)

    @property
    def n_episodes(self) -> int:
        return self.reader.n_episodes

    def episode_features(self, episode: int) -> np.ndarray:
        """World-frame ``(T, 220)`` features of one episode."""
        return frames_to_features(self.reader.read_episode(episode, list(PER_FRAME_ARRAYS)))

    def find_episode(self, key: str | int) -> int:
        """Episode index from an index or an ``episode_id`` string."""
        if isinstance(key, int) or (isinstance(key, str) and key.isdigit()):
            i = int(key)
            if not 0 <= i < self.n_episodes:
                raise KeyError(f"episode {i} out of range [0, {self.n_episodes})")
            return i
        ids = self.episodes.column("episode_id").to_pylist()
        if key not in ids:
            raise KeyError(f"no episode with id {key!r} in {self.path / EPISODES_FILE}")
        return ids.index(key)

    # ---- integrity
    def verify(self, checksums: bool = True) -> dict[str, int]:
        """Store integrity (``EpisodeStoreReader.verify``) plus the manifest against the store: rows,
        lengths, object ids known, text ids valid, splits cover each episode once, stats shape."""
        rep = self.reader.verify(checksums=checksums)
        t = self.episodes
        if t.num_rows != rep.n_episodes:
            raise StoreIntegrityError(
                f"{self.path}: {EPISODES_FILE} has {t.num_rows} rows; the store has {rep.n_episodes} episodes"
            )
        lengths = np.asarray(t.column("length").to_pylist(), dtype=np.int64)
        if not np.array_equal(lengths, self.reader.episode_lengths):
            bad = np.flatnonzero(lengths != self.reader.episode_lengths)[:5].tolist()
            raise StoreIntegrityError(
                f"{self.path}: manifest lengths differ from episode_ends at episodes {bad}"
            )
        unknown = sorted(set(t.column("object_id").to_pylist()) - set(self.object_index))
        if unknown:
            raise StoreIntegrityError(
                f"{self.path}: episodes use objects {unknown} missing from {OBJECTS_FILE}"
            )
        tid = np.asarray(t.column("text_id").to_pylist(), dtype=np.int64)
        if len(tid) and (tid.min() < 0 or tid.max() >= len(self.texts)):
            raise StoreIntegrityError(
                f"{self.path}: text_id outside [0, {len(self.texts)}) in {EPISODES_FILE}"
            )
        covered = sorted(i for v in self.splits.values() for i in v)
        if covered != list(range(rep.n_episodes)):
            raise StoreIntegrityError(
                f"{self.path}: {SPLITS_FILE} does not assign every episode exactly once"
            )
        mean, std = self.stats
        if mean.shape != (FEATURE_DIM_WITH_CONTACTS,) or std.shape != mean.shape or not np.all(std > 0):
            raise StoreIntegrityError(
                f"{self.path}: {STATS_FILE} must hold mean/std of shape (220,) with std > 0"
            )
        return {"episodes": rep.n_episodes, "frames": rep.n_frames, "shards": rep.n_shards}
