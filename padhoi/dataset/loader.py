"""Windowed torch loader of the HOI dataset (CHOIS-style 120-frame canonical windows).

Each worker process loads the split's episodes once as whole blocks (``EpisodeStoreReader``
reads whole shards), builds world-frame features for every frame, and then cuts, canonicalises
and pads windows in numpy. The dataset object itself only carries paths and indices, so it
pickles cheaply into ``spawn`` workers.

Item (a dict, default-collatable)::

    motion     (W, D) float32   canonical-frame features (D = 220 with contacts, 216 without);
                                normalised by the stored stats when normalize=True
    valid      (W,)   bool      True for the ``length`` real frames
    length     int              valid frames; frames >= length repeat the last valid frame
    cond_mask  (W, D) bool      padhoi.dataset.features.condition_mask(W, length, D)
    bps        (1024, 3) float32  object BPS (object frame)
    text, text_id, object_id, source   str / int / str / str
    episode, start                     int (store episode index, first frame in the episode)
    canon      (3,) float32     (yaw, x, y): features.decanonicalize(motion, canon) → world
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from padhoi.dataset.features import (
    FEATURE_DIM,
    FEATURE_DIM_WITH_CONTACTS,
    WAYPOINT_FRAMES,
    canonicalize_window,
    condition_mask,
)
from padhoi.dataset.splits import SPLIT_NAMES
from padhoi.dataset.store import PER_FRAME_ARRAYS, HOIDataStore, frames_to_features, window_starts


class HOIWindowDataset(Dataset):
    """Windows of one split of a built dataset folder.

    ``split``: train | val | test_unseen | unused | all. ``window`` frames per item (120);
    ``stride`` frames between window starts (default ``window // 4``); episodes shorter than
    ``min_length`` frames are left out; ``with_contacts`` keeps the 4 contact channels (D = 220);
    ``normalize`` maps motion to (x - mean) / std with the stored training stats;
    ``waypoint_frames`` give the object-xy condition frames of the mask.
    """

    def __init__(
        self,
        store_path: str | Path,
        split: str = "train",
        window: int = 120,
        stride: int | None = None,
        *,
        min_length: int = 1,
        with_contacts: bool = True,
        normalize: bool = False,
        waypoint_frames: Sequence[int] = WAYPOINT_FRAMES,
        episodes: Sequence[int] | None = None,
    ):
        if split not in (*SPLIT_NAMES, "all"):
            raise ValueError(f"HOIWindowDataset: split={split!r}; use one of {(*SPLIT_NAMES, 'all')}")
        if window < 2:
            raise ValueError(f"HOIWindowDataset: window={window} must be >= 2 frames")
        self.store_path = Path(store_path)
        self.split = split
        self.window = int(window)
        self.stride = int(stride) if stride is not None else max(self.window // 4, 1)
        if self.stride < 1:
            raise ValueError(f"HOIWindowDataset: stride={stride} must be >= 1")
        self.with_contacts = with_contacts
        self.normalize = normalize
        self.waypoint_frames = tuple(int(f) for f in waypoint_frames)
        self.dim = FEATURE_DIM_WITH_CONTACTS if with_contacts else FEATURE_DIM
        store = HOIDataStore(self.store_path)
        ids = list(range(store.n_episodes)) if split == "all" else store.splits.get(split, [])
        if episodes is not None:
            ids = [i for i in episodes if i in set(ids)]
        table = store.episodes
        lengths = np.asarray(table.column("length").to_pylist(), dtype=np.int64)
        self.episodes = [i for i in ids if lengths[i] >= min_length]
        self._lengths = {i: int(lengths[i]) for i in self.episodes}
        self._text_id = table.column("text_id").to_pylist()
        self._object_id = table.column("object_id").to_pylist()
        self._source = table.column("source").to_pylist()
        self.texts = store.texts
        mean, std = store.stats
        self._mean, self._std = mean[: self.dim], std[: self.dim]
        self._bps_table = store.objects["bps"]
        self.bps_basis = store.bps_basis  # (1024, 3) or None: basis + bps delta = object surface point
        self._obj_index = store.object_index
        self.index = np.asarray(
            [
                (e, s)
                for e in self.episodes
                for s in window_starts(self._lengths[e], self.window, self.stride)
            ],
            dtype=np.int64,
        ).reshape(-1, 2)
        self._frames: np.ndarray | None = None  # loaded lazily, once per process
        self._offsets: dict[int, int] = {}

    # ---- data
    @property
    def stats(self) -> tuple[np.ndarray, np.ndarray]:
        """``(mean, std)`` ``(D,)`` float32 of the training windows (canonical frame)."""
        return self._mean, self._std

    def _load(self) -> None:
        """Read the split's episodes as whole blocks into one ``(F, 220)`` float32 feature array."""
        store = HOIDataStore(self.store_path)
        reader = store.reader
        arrays = reader.load(list(PER_FRAME_ARRAYS))  # whole shards, once
        feats, off = [], 0
        for e in self.episodes:
            s, t = reader.episode_range(e)
            feats.append(frames_to_features({k: v[s:t] for k, v in arrays.items()}))
            self._offsets[e] = off
            off += t - s
        self._frames = (
            np.concatenate(feats, 0) if feats else np.zeros((0, FEATURE_DIM_WITH_CONTACTS), np.float32)
        )

    def __len__(self) -> int:
        return len(self.index)

    def window_features(self, i: int) -> tuple[np.ndarray, int, np.ndarray]:
        """Window ``i`` → (canonical features ``(W, D)`` float32 padded, valid length, canon ``(3,)``)."""
        if self._frames is None:
            self._load()
        e, s = (int(v) for v in self.index[i])
        n = min(self.window, self._lengths[e] - s)
        base = self._offsets[e] + s
        w = self._frames[base : base + n, : self.dim]
        if n < self.window:
            w = np.concatenate([w, np.repeat(w[-1:], self.window - n, 0)], 0)
        canon_w, canon = canonicalize_window(w)
        return canon_w.astype(np.float32), n, canon.astype(np.float32)

    def __getitem__(self, i: int) -> dict[str, Any]:
        if not -len(self) <= i < len(self):
            raise IndexError(f"window {i} out of range [0, {len(self)})")
        i = i % len(self)
        motion, n, canon = self.window_features(i)
        if self.normalize:
            motion = (motion - self._mean) / self._std
        e, s = (int(v) for v in self.index[i])
        valid = np.zeros(self.window, dtype=bool)
        valid[:n] = True
        obj = self._object_id[e]
        return {
            "motion": torch.from_numpy(np.ascontiguousarray(motion, dtype=np.float32)),
            "valid": torch.from_numpy(valid),
            "length": n,
            "cond_mask": torch.from_numpy(condition_mask(self.window, n, self.dim, self.waypoint_frames)),
            "bps": torch.from_numpy(
                np.ascontiguousarray(self._bps_table[self._obj_index[obj]], dtype=np.float32)
            ),
            "text": self.texts[self._text_id[e]],
            "text_id": int(self._text_id[e]),
            "object_id": obj,
            "source": self._source[e],
            "episode": e,
            "start": s,
            "canon": torch.from_numpy(canon),
        }

    def denormalize(self, motion: Any) -> Any:
        """Inverse of ``normalize`` on ``(..., W, D)`` numpy or torch motion."""
        mean, std = self._mean, self._std
        if isinstance(motion, torch.Tensor):
            mean, std = torch.as_tensor(mean, dtype=motion.dtype), torch.as_tensor(std, dtype=motion.dtype)
        return motion * std + mean


def make_loader(
    dataset: HOIWindowDataset,
    batch_size: int = 32,
    shuffle: bool = True,
    num_workers: int = 0,
    seed: int = 0,
    drop_last: bool = False,
) -> torch.utils.data.DataLoader:
    """A DataLoader with spawn workers (never fork) and a seeded shuffle."""
    gen = torch.Generator().manual_seed(seed)
    kwargs: dict[str, Any] = {}
    if num_workers > 0:
        kwargs.update(multiprocessing_context="spawn", persistent_workers=True)
    return torch.utils.data.DataLoader(
        dataset,
        batch_size=batch_size,
        shuffle=shuffle,
        num_workers=num_workers,
        generator=gen,
        drop_last=drop_last,
        **kwargs,
    )
