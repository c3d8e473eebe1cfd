"""storage.episodic: round trips, shard-owned parallel writes, atomic commit, corruption detection, Parquet."""

from __future__ import annotations

import json
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from episodic_fixtures import LENGTHS, SPECS, build, episodes, write_shards_in_threads

from storage.episodic import (
    ChecksumMismatchError,
    EpisodeStoreReader,
    EpisodeStoreWriter,
    IncompleteStoreError,
    MissingShardError,
    SchemaMismatchError,
    TruncatedArrayError,
)
from storage.tables import parquet_metadata, read_parquet, write_parquet


def test_round_trip_ragged_episodes(tmp_path: Path) -> None:
    eps = episodes()
    url = build(tmp_path / "s.zarr", eps, attrs={"fps": 30})
    r = EpisodeStoreReader(url, schema="test", schema_version=2, cache_bytes=2000)
    assert r.n_episodes == len(LENGTHS) and r.n_frames == sum(LENGTHS)
    assert r.episode_ends.tolist() == np.cumsum(LENGTHS).tolist()
    assert r.attrs == {"fps": 30}
    for i, e in enumerate(eps):
        got = r.read_episode(i)
        np.testing.assert_array_equal(got["pos"], e["pos"])
        np.testing.assert_array_equal(got["flag"], e["flag"])
    whole = r.read_array("pos")
    np.testing.assert_array_equal(whole, np.concatenate([e["pos"] for e in eps]))
    np.testing.assert_array_equal(r.read_frames("pos", 120, 400), whole[120:400])  # spans 3 shards
    assert r.read_frames("pos", 5, 5).shape == (0, 3)
    rep = r.verify()
    assert rep.n_shards == int(np.ceil(sum(LENGTHS) / 128))
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # staging renamed away


def test_shard_pieces_cover_frames_exactly(tmp_path: Path) -> None:
    w = EpisodeStoreWriter.create(
        tmp_path / "s.zarr", SPECS, LENGTHS, schema="t", schema_version=1, chunk_frames=32, shard_frames=128
    )
    covered = []
    for k in range(w.n_shards):
        s, e = w.shard_range(k)
        pieces = w.shard_pieces(k)
        assert sum(b - a for _, a, b in pieces) == e - s
        covered += [(ep, f) for ep, a, b in pieces for f in range(a, b)]
    assert covered == [(ep, f) for ep, n in enumerate(LENGTHS) for f in range(n)]
    w.abort()
    assert not any(tmp_path.iterdir())


def test_parallel_writers_own_distinct_shards(tmp_path: Path) -> None:
    eps = episodes(3)
    w = EpisodeStoreWriter.create(
        tmp_path / "p.zarr", SPECS, LENGTHS, schema="t", schema_version=1, chunk_frames=32, shard_frames=64
    )
    cat = {n: np.concatenate([e[n] for e in eps]) for n in SPECS}
    write_shards_in_threads(w, cat)
    r = EpisodeStoreReader(w.commit())
    r.verify()
    np.testing.assert_array_equal(r.read_array("pos"), cat["pos"])


def _spawn_write(staging: str, k: int, blocks: dict) -> int:
    EpisodeStoreWriter.attach(staging).write_shard(k, blocks)
    return k


@pytest.mark.slow
def test_parallel_writers_spawn_processes(tmp_path: Path) -> None:
    eps = episodes(4)
    w = EpisodeStoreWriter.create(
        tmp_path / "p.zarr", SPECS, LENGTHS, schema="t", schema_version=1, chunk_frames=32, shard_frames=128
    )
    cat = {n: np.concatenate([e[n] for e in eps]) for n in SPECS}
    with ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as pool:
        futs = [
            pool.submit(
                _spawn_write, w.staging_url, k, {n: v[slice(*w.shard_range(k))] for n, v in cat.items()}
            )
            for k in range(w.n_shards)
        ]
        assert sorted(f.result() for f in futs) == list(range(w.n_shards))
    r = EpisodeStoreReader(w.commit())
    r.verify()
    np.testing.assert_array_equal(r.read_array("flag"), cat["flag"])


def test_interrupted_write_leaves_nothing_visible(tmp_path: Path) -> None:
    url = tmp_path / "s.zarr"
    eps = episodes()
    w = EpisodeStoreWriter.create(
        url, SPECS, LENGTHS, schema="t", schema_version=1, chunk_frames=32, shard_frames=128
    )
    s, e = w.shard_range(0)
    cat = {n: np.concatenate([x[n] for x in eps]) for n in SPECS}
    w.write_shard(0, {n: v[s:e] for n, v in cat.items()})
    # "crash" here: the final path does not exist, the staging area is hidden and uncommitted
    assert not url.exists()
    with pytest.raises(IncompleteStoreError, match="no episode store"):
        EpisodeStoreReader(url)
    with pytest.raises(IncompleteStoreError, match="never committed"):
        EpisodeStoreReader(w.staging_url)
    with pytest.raises(IncompleteStoreError, match="never written"):
        w.commit()
    assert not url.exists()


def test_overwrite_replaces_atomically(tmp_path: Path) -> None:
    url = tmp_path / "s.zarr"
    build(url, episodes(0))
    with pytest.raises(FileExistsError, match="overwrite=True"):
        build(url, episodes(1))
    build(url, episodes(1), overwrite=True)
    np.testing.assert_array_equal(EpisodeStoreReader(url).read_episode(0)["pos"], episodes(1)[0]["pos"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.zarr"]


def test_detects_missing_shard(tmp_path: Path) -> None:
    url = Path(build(tmp_path / "s.zarr"))
    (url / "data" / "pos" / "c" / "2" / "0").unlink()
    with pytest.raises(MissingShardError, match="'pos' shard 2"):
        EpisodeStoreReader(url).verify(checksums=False)


def test_detects_truncated_shard_file(tmp_path: Path) -> None:
    url = Path(build(tmp_path / "s.zarr"))
    f = url / "data" / "flag" / "c" / "1" / "0"
    f.write_bytes(f.read_bytes()[:-20])
    with pytest.raises(TruncatedArrayError, match="'flag' shard 1"):
        EpisodeStoreReader(url).verify()


def test_detects_truncated_array(tmp_path: Path) -> None:
    url = Path(build(tmp_path / "s.zarr"))
    meta = url / "data" / "pos" / "zarr.json"
    m = json.loads(meta.read_text())
    m["shape"][0] -= 10
    meta.write_text(json.dumps(m))
    with pytest.raises(TruncatedArrayError, match="'pos' has shape"):
        EpisodeStoreReader(url).verify(checksums=False)


def test_detects_changed_content(tmp_path: Path) -> None:
    eps = episodes()
    url = Path(build(tmp_path / "s.zarr", eps))
    # rewrite one shard with different data through zarr (same size class, valid encoding)
    import zarr

    arr = zarr.open_array(zarr.storage.LocalStore(url), path="data/pos", mode="r+")
    block = arr[0:128]
    block[3, 1] += 1.0
    arr[0:128] = block
    size = (url / "data" / "pos" / "c" / "0" / "0").stat().st_size
    info = json.loads((url / "zarr.json").read_text())
    info["attributes"]["episodic"]["arrays"]["pos"]["nbytes"][0] = size  # hide the size change
    (url / "zarr.json").write_text(json.dumps(info))
    with pytest.raises(ChecksumMismatchError, match="'pos' shard 0"):
        EpisodeStoreReader(url).verify()


def test_detects_schema_mismatch(tmp_path: Path) -> None:
    url = Path(build(tmp_path / "s.zarr"))
    with pytest.raises(SchemaMismatchError, match="version 2"):
        EpisodeStoreReader(url, schema="test", schema_version=3)
    with pytest.raises(SchemaMismatchError, match="expected 'other'"):
        EpisodeStoreReader(url, schema="other")
    info = json.loads((url / "zarr.json").read_text())
    info["attributes"]["episodic"]["format_version"] = 99
    (url / "zarr.json").write_text(json.dumps(info))
    with pytest.raises(SchemaMismatchError, match="format_version 99"):
        EpisodeStoreReader(url)


def test_bad_writes_are_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="multiple"):
        EpisodeStoreWriter.create(
            tmp_path / "a", SPECS, [3], schema="t", schema_version=1, chunk_frames=30, shard_frames=64
        )
    with pytest.raises(ValueError, match="> 0"):
        EpisodeStoreWriter.create(tmp_path / "a", SPECS, [3, 0], schema="t", schema_version=1)
    w = EpisodeStoreWriter.create(
        tmp_path / "b", SPECS, [10], schema="t", schema_version=1, chunk_frames=8, shard_frames=16
    )
    with pytest.raises(ValueError, match="expected \\(10, 3\\)"):
        w.write_shard(0, {"pos": np.zeros((9, 3)), "flag": np.zeros((10, 2))})
    with pytest.raises(ValueError, match="declared"):
        w.write_episodes([{"pos": np.zeros((11, 3)), "flag": np.zeros((11, 2))}])
    w.abort()


def test_fsspec_url_round_trip() -> None:
    eps = episodes(5)
    url = build("memory://episodic-test/s.zarr", eps)
    r = EpisodeStoreReader(url)
    r.verify()
    np.testing.assert_array_equal(r.read_episode(2)["pos"], eps[2]["pos"])


def test_empty_store(tmp_path: Path) -> None:
    w = EpisodeStoreWriter.create(tmp_path / "e.zarr", SPECS, [], schema="t", schema_version=1)
    w.write_episodes([])
    r = EpisodeStoreReader(w.commit())
    assert r.n_episodes == 0 and r.read_array("pos").shape == (0, 3)
    r.verify()


def test_parquet_helpers(tmp_path: Path) -> None:
    schema = pa.schema([("id", pa.string()), ("length", pa.int64()), ("success", pa.bool_())])
    rows = [{"id": "a", "length": 3, "success": None}, {"id": "b", "length": 7, "success": True}]
    p = write_parquet(tmp_path / "m" / "t.parquet", rows, schema=schema, metadata={"schema_version": 4})
    t = read_parquet(p, filters=[("length", ">", 4)])
    assert t.column("id").to_pylist() == ["b"]
    assert parquet_metadata(p) == {"schema_version": "4"}
    empty = write_parquet(tmp_path / "e.parquet", [], schema=schema)
    assert read_parquet(empty).schema.names == ["id", "length", "success"]
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_parquet(tmp_path / "missing.parquet")


def test_all_zero_shards_are_written(tmp_path: Path) -> None:
    eps = [{"pos": np.zeros((n, 3), np.float32), "flag": np.zeros((n, 2), np.uint8)} for n in LENGTHS]
    r = EpisodeStoreReader(build(tmp_path / "z.zarr", eps))
    r.verify()  # every shard file exists although its content equals the fill value
    assert r.read_array("pos").shape == (sum(LENGTHS), 3)
