"""The artifact store and the Zarr episode store on a real S3 API: a local moto server, ``s3://`` roots.

One ``ThreadedMotoServer`` per module (127.0.0.1, a free port) and one bucket; each test works under its own
prefix. The stores reach the server as a user's run does, through the environment (``AWS_ENDPOINT_URL`` and
dummy credentials, read by botocore under s3fs), so ``store.root = s3://…`` needs no other option.
"""

from __future__ import annotations

import json
import logging
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import boto3
import numpy as np
import pytest
from moto.server import ThreadedMotoServer
from s3fs import S3FileSystem
from spine_fixtures import statuses
from zarr.core.sync import sync as zarr_sync

from storage import ArtifactCorruptError, ArtifactStore
from storage.episodic import EpisodeStoreReader, EpisodeStoreWriter, IncompleteStoreError, MissingShardError

TESTS = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(TESTS / "faults"), str(TESTS / "dataset")]
from episodic_fixtures import LENGTHS, SPECS, episodes, write_shards_in_threads  # noqa: E402
from faults_fixtures import publish  # noqa: E402

BUCKET = "padhoi-test"
# A writer process: publishes ``stage/key`` artifacts (payload = the key) with ``faults_fixtures.publish``;
# with "kill" it SIGKILLs itself once its first object (data.bin) lands, before manifest.json: no cleanup.
WRITER = """
import os, signal, sys
sys.path.insert(0, sys.argv[1])
from faults_fixtures import publish
from storage import ArtifactStore
store = ArtifactStore(sys.argv[2])
if sys.argv[3] == "kill":
    upload = store.fs.put_file
    def put_file(lpath, rpath, **kw):
        upload(lpath, rpath, **kw)
        os.kill(os.getpid(), signal.SIGKILL)
    store.fs.put_file = put_file
for job in sys.argv[4:]:
    stage, key = job.split("/")
    publish(store, stage, key, key.encode())
"""


@pytest.fixture(scope="module")
def s3_endpoint() -> Iterator[str]:
    """A moto S3 server with bucket ``BUCKET``; the environment points botocore at it (dummy credentials)."""
    werkzeug = logging.getLogger("werkzeug")  # one log line per request otherwise
    level = werkzeug.level
    werkzeug.setLevel(logging.WARNING)
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    endpoint = f"http://{host}:{port}"
    with pytest.MonkeyPatch.context() as mp:
        for name in ("AWS_PROFILE", "AWS_SESSION_TOKEN", "AWS_ENDPOINT_URL_S3"):
            mp.delenv(name, raising=False)
        mp.setenv("AWS_ACCESS_KEY_ID", "testing")
        mp.setenv("AWS_SECRET_ACCESS_KEY", "testing")
        mp.setenv("AWS_DEFAULT_REGION", "us-east-1")
        mp.setenv("AWS_ENDPOINT_URL", endpoint)
        S3FileSystem.clear_instance_cache()  # no s3fs instance made before this environment
        boto3.client("s3").create_bucket(Bucket=BUCKET)
        try:
            yield endpoint
        finally:
            _close_async_clients()
            S3FileSystem.clear_instance_cache()  # none left pointing at a stopped server
            server.stop()
            werkzeug.setLevel(level)


def _close_async_clients() -> None:
    """Close the S3 clients of zarr's asynchronous s3fs instances (s3fs closes only its sync ones at exit;
    these would log 'Unclosed client session')."""
    for fs in list(S3FileSystem._cache.values()):
        creator = getattr(fs, "_s3creator", None)
        if fs.asynchronous and creator is not None:
            zarr_sync(creator.__aexit__(None, None, None))


@pytest.fixture()
def s3_root(s3_endpoint: str) -> str:
    """A fresh, empty prefix of the bucket."""
    return f"s3://{BUCKET}/{uuid.uuid4().hex[:12]}"


def _writers(root: str, jobs: list[list[str]], mode: str = "publish") -> list[int]:
    """Run one ``WRITER`` process per job list, all at once; their return codes."""
    procs = [
        subprocess.Popen([sys.executable, "-c", WRITER, str(TESTS / "faults"), root, mode, *job])
        for job in jobs
    ]
    return [p.wait(timeout=60) for p in procs]


def test_round_trip_verify_and_damage(s3_root: str, tmp_path: Path) -> None:
    store = ArtifactStore(s3_root, cache_dir=tmp_path / "cache")
    ref = publish(store, "objects", "k" * 64, b"payload")
    assert store.fs.exists(f"{store.root}/.padhoi-store.json")  # the marker landed on S3
    assert store.verify("objects", ref.key) == [] and [m.key for m in store.list()] == [ref.key]
    assert (store.open_local(ref) / "data.bin").read_bytes() == b"payload"
    obj = f"{store.artifact_path('objects', ref.key)}/data.bin"
    store.fs.pipe(obj, b"paylaod")  # same size, other bytes
    problems = store.verify("objects", ref.key)
    assert problems and "sha256 mismatch" in problems[0]
    assert store.verify("objects", ref.key, deep=False) == []  # a size-only check cannot see it
    with pytest.raises(ArtifactCorruptError):
        store.open_local(ref)
    store.fs.rm(obj)
    assert store.verify("objects", ref.key) == ["missing file data.bin"]
    publish(store, "objects", ref.key, b"payload")  # a corrupt copy is replaced
    assert store.verify("objects", ref.key) == []
    store.fs.rm(f"{store.artifact_path('objects', ref.key)}/manifest.json")
    assert "manifest.json is missing" in store.verify("objects", ref.key)[0]
    assert not store.is_valid("objects", ref.key) and store.list() == []


def test_a_writer_killed_mid_upload_publishes_nothing(s3_root: str, tmp_path: Path) -> None:
    key = "d" * 64
    assert _writers(s3_root, [[f"objects/{key}"]], mode="kill") == [-signal.SIGKILL]
    store = ArtifactStore(s3_root, cache_dir=tmp_path / "cache")
    assert store.fs.exists(f"{store.artifact_path('objects', key)}/data.bin")  # killed mid-publish
    assert not store.exists("objects", key) and store.list() == []
    (entry,) = store.entries()
    assert entry.key == key and "manifest.json is missing" in str(entry.problem)
    assert not store.is_valid("objects", key)  # a rerun recomputes it ...
    publish(store, "objects", key, key.encode())
    assert store.verify("objects", key) == []  # ... and publishes over the partial upload


def test_gc_keeps_referenced_and_leased_and_removes_the_rest(s3_root: str, tmp_path: Path) -> None:
    store = ArtifactStore(s3_root, cache_dir=tmp_path / "cache")
    a = publish(store, "a", "a1" * 32)
    b = publish(store, "b", "b1" * 32, upstream={"a": a.key})
    publish(store, "a", "a2" * 32)  # unreferenced
    store.fs.pipe(f"{store.artifact_path('a', 'a3' * 32)}/data.bin", b"x")  # an interrupted upload
    store.record_run("run1", {"b": b})
    with store.lease("live-run"):  # an in-progress run: nothing newer than its start is removed
        (lease,) = store.leases()
        assert lease["run_id"] == "live-run" and not lease["stale"]
        assert store.gc() == []
    assert store.leases() == []  # released: the lease object is gone
    assert store.gc() == ["a/" + "a2" * 32, "a/" + "a3" * 32]
    assert store.is_valid("a", a.key) and store.is_valid("b", b.key)
    assert [e.key for e in store.entries()] == [b.key, a.key]
    # another machine (its own S3 client) starts a run and uploads a4: gc here sees its lease at once
    other, now, a4 = S3FileSystem(skip_instance_cache=True), time.time(), "a4" * 32
    lease = {"run_id": "remote", "pid": 1, "host": "elsewhere", "started_ts": now, "heartbeat_ts": now}
    other.pipe(
        f"{store.root}/runs/remote.inprogress", json.dumps({**lease, "artifacts": [["a", a4]]}).encode()
    )
    other.pipe(f"{store.artifact_path('a', a4)}/data.bin", b"uploading")
    assert [d["run_id"] for d in store.leases()] == ["remote"] and store.gc() == []
    assert store.fs.exists(f"{store.artifact_path('a', a4)}/data.bin")


def test_concurrent_writer_processes_all_land(s3_root: str, tmp_path: Path) -> None:
    jobs = [[f"s{w}/{w}{i}" + "0" * 62 for i in range(2)] for w in range(3)]
    # three processes on one fresh root: they race on creating the store's marker too
    assert _writers(s3_root, jobs) == [0, 0, 0]
    store = ArtifactStore(s3_root, cache_dir=tmp_path / "cache")
    health = store.verify_all()
    assert sorted(health) == sorted(job for js in jobs for job in js) and not any(health.values())
    refs = [store.ref(*job.split("/")) for js in jobs for job in js]
    readers = [r for r in refs for _ in range(3)]  # three at once per artifact, racing for its cache folder
    with ThreadPoolExecutor(len(readers)) as pool:
        folders = list(pool.map(store.open_local, readers))
    assert [(f / "data.bin").read_bytes() for f in folders] == [r.key.encode() for r in readers]


def test_episode_store_on_s3(s3_endpoint: str, s3_root: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("AWS_ENDPOINT_URL")  # the endpoint comes through storage_options alone
    opts = {"endpoint_url": s3_endpoint}
    url, eps = f"{s3_root}/episodes.zarr", episodes(7)
    w = EpisodeStoreWriter.create(
        url,
        SPECS,
        LENGTHS,
        schema="test",
        schema_version=2,
        chunk_frames=32,
        shard_frames=128,
        storage_options=opts,
    )
    frames = {n: np.concatenate([e[n] for e in eps]) for n in SPECS}
    write_shards_in_threads(w, frames, storage_options=opts)  # 3 writers, each its own shards
    with pytest.raises(IncompleteStoreError, match="never committed"):
        EpisodeStoreReader(url, storage_options=opts)
    assert w.commit() == url
    r = EpisodeStoreReader(url, schema="test", schema_version=2, storage_options=opts)
    assert r.verify().n_shards == w.n_shards == 6 and r.episode_lengths.tolist() == LENGTHS
    for i, e in enumerate(eps):
        got = r.read_episode(i)
        np.testing.assert_array_equal(got["pos"], e["pos"])
        np.testing.assert_array_equal(got["flag"], e["flag"])
    fs = S3FileSystem(endpoint_url=s3_endpoint)
    fs.rm(f"{url.removeprefix('s3://')}/data/pos/c/2/0")  # shard 2 of pos
    with pytest.raises(MissingShardError, match="'pos' shard 2"):
        EpisodeStoreReader(url, storage_options=opts)


def test_flow_on_an_s3_store(
    prefect_harness, toy_stages, toy_profile, s3_root: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from flows.pipeline import run_flow

    monkeypatch.setenv("PADHOI_CACHE_DIR", str(tmp_path / "cache"))  # local copies of the S3 artifacts
    prof, overrides = toy_profile(), [f"store.root={s3_root}"]
    assert set(statuses(run_flow("full", prof, overrides)).values()) == {"computed"}  # p: 3 parts fanned out
    store = ArtifactStore(s3_root)
    (b,) = store.list("b")
    obj = f"{store.artifact_path('b', b.key)}/b.txt"
    store.fs.pipe(obj, store.fs.cat(obj)[::-1] + b"!")  # damaged on S3: recomputed, the rest reused
    rows = run_flow("full", prof, overrides)
    assert statuses(rows) == {"a": "reused", "b": "computed", "c": "reused", "p": "reused"}
    assert toy_stages["calls"] == {"a": 1, "b": 2, "c": 1, "parts": 3}
    assert not any(store.verify_all().values()) and len(store.runs()) == 2 and store.leases() == []
    assert not (tmp_path / "store").exists()  # nothing went to the profile's local root
