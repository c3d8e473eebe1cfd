"""Ragged episodes and store builders for the ``storage.episodic`` tests (local, ``memory://``, S3 URLs)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from storage.episodic import ArraySpec, EpisodeStoreWriter

SPECS = {"pos": ArraySpec((3,)), "flag": ArraySpec((2,), "uint8")}
LENGTHS = [100, 37, 250, 5, 300, 1]


def episodes(seed: int = 0) -> list[dict[str, np.ndarray]]:
    """One random episode per ``LENGTHS`` entry, arrays as ``SPECS``."""
    rng = np.random.default_rng(seed)
    return [
        {
            "pos": rng.normal(size=(n, 3)).astype(np.float32),
            "flag": (rng.random((n, 2)) > 0.5).astype(np.uint8),
        }
        for n in LENGTHS
    ]


def build(url: Any, eps: list[dict[str, np.ndarray]] | None = None, **kw: Any) -> str:
    """Create, write serially and commit a ``test`` v2 store (chunks 32, shards 128 frames); its final URL."""
    eps = eps or episodes()
    w = EpisodeStoreWriter.create(
        url,
        SPECS,
        [len(e["pos"]) for e in eps],
        schema="test",
        schema_version=2,
        chunk_frames=32,
        shard_frames=128,
        **kw,
    )
    w.write_episodes(eps)
    return w.commit()


def write_shards_in_threads(
    w: EpisodeStoreWriter,
    frames: dict[str, np.ndarray],
    workers: int = 3,
    storage_options: dict | None = None,
) -> None:
    """Every shard of ``w`` written by ``workers`` threads, each its own ``attach``-ed writer owning shards
    ``i, i + workers, …``; ``frames`` are the whole arrays (all episodes concatenated)."""

    def worker(shards: list[int]) -> None:
        mine = EpisodeStoreWriter.attach(w.staging_url, storage_options)  # an independent writer per worker
        for k in shards:
            s, e = mine.shard_range(k)
            mine.write_shard(k, {n: v[s:e] for n, v in frames.items()})

    with ThreadPoolExecutor(workers) as pool:  # a worker's error is raised here
        list(pool.map(worker, [list(range(i, w.n_shards, workers)) for i in range(workers)]))
