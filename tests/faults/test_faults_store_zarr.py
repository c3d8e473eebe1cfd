"""A damaged Zarr episode store is an error naming the store path and the array, never zeros."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from padhoi.dataset.loader import HOIWindowDataset
from padhoi.dataset.store import STORE_DIR, HOIDataStore
from storage.episodic import MissingShardError, StoreIntegrityError, TruncatedArrayError


def _shard(ds: Path, array: str, k: int = 0) -> Path:
    folder = ds / STORE_DIR / "data" / array / "c" / str(k)
    (path,) = [p for p in folder.rglob("*") if p.is_file()]
    return path


def test_tiny_dataset_reads(tiny_dataset):
    ds = HOIWindowDataset(tiny_dataset, "all", window=32)
    assert len(ds) > 0 and np.abs(ds[0]["motion"].numpy()).sum() > 0


def test_deleted_chunk_is_an_error_not_zeros(tiny_dataset):
    victim = _shard(tiny_dataset, "rot6d", 1)
    victim.unlink()
    with pytest.raises(MissingShardError) as err:
        HOIWindowDataset(tiny_dataset, "all", window=32)
    msg = str(err.value)
    assert str(tiny_dataset / STORE_DIR) in msg and "'rot6d'" in msg and str(victim) in msg
    assert "rebuild" in msg


def test_truncated_chunk_names_path_and_array(tiny_dataset):
    victim = _shard(tiny_dataset, "joints", 0)
    victim.write_bytes(victim.read_bytes()[:-7])
    with pytest.raises(TruncatedArrayError) as err:
        HOIDataStore(tiny_dataset)
    msg = str(err.value)
    assert str(tiny_dataset / STORE_DIR) in msg and "'joints'" in msg and str(victim) in msg


def test_undecodable_chunk_names_path_and_array(tiny_dataset):
    victim = _shard(tiny_dataset, "obj_trans", 0)
    data = bytearray(victim.read_bytes())
    data[:16] = b"\xff" * 16  # same size, the first chunk's zstd frame is garbage
    victim.write_bytes(bytes(data))
    ds = HOIWindowDataset(tiny_dataset, "all", window=32)  # sizes agree: opens
    with pytest.raises(StoreIntegrityError) as err:
        ds[0]
    msg = str(err.value)
    assert str(tiny_dataset / STORE_DIR) in msg and "'obj_trans'" in msg and "fail to decode" in msg


def test_deleted_episode_ends_chunk(tiny_dataset):
    (tiny_dataset / STORE_DIR / "meta" / "episode_ends" / "c" / "0").unlink()
    with pytest.raises(MissingShardError, match="meta/episode_ends chunk is missing"):
        HOIDataStore(tiny_dataset)
