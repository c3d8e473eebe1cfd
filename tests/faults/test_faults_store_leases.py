"""gc during a run: an in-progress lease protects the run's artifacts and staging folders (and anything
newer than its start); stale leases (dead pid on this host, or no heartbeat for ``LEASE_EXPIRY_S`` on any host) are
ignored and removed."""

from __future__ import annotations

import datetime as _dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from faults_fixtures import publish

from storage import ArtifactStore
from storage import store as store_module
from storage.store import LEASE_EXPIRY_S, LEASE_SLACK_S, LEASE_SUFFIX, MANIFEST, RUNS


def _age(store: ArtifactStore, stage: str, key: str, seconds: float) -> None:
    """Make an artifact look ``seconds`` old (manifest ``created`` and folder mtime)."""
    folder = Path(store.artifact_path(stage, key))
    man = json.loads((folder / MANIFEST).read_text())
    t = _dt.datetime.now(_dt.UTC).timestamp() - seconds
    man["created"] = _dt.datetime.fromtimestamp(t, _dt.UTC).isoformat()
    (folder / MANIFEST).write_text(json.dumps(man))
    os.utime(folder, (t, t))


def test_gc_leaves_an_in_progress_run_alone(store):
    old = 2 * LEASE_SLACK_S + 60
    pinned = publish(store, "a", "pinned")
    store.record_run("done", {"a": pinned})
    for key in ("reused", "garbage"):
        publish(store, "a", key)
        _age(store, "a", key, old)
    stale_staging = store.staging_dir()
    os.utime(stale_staging, (0, 0))  # a crashed run's leftover
    with store.lease("run-x") as lease:
        assert Path(store.root, RUNS, "run-x" + LEASE_SUFFIX).exists()
        lease.add([("a", "reused")])  # the run reuses an old, unpinned artifact
        staging = store.staging_dir()  # the run is writing a stage
        (staging / "half.bin").write_bytes(b"partial")
        lease.add(staging=[staging])
        fresh = publish(store, "b", "fresh")  # just published, not yet pinned by a run record
        removed = store.gc()
        assert sorted(removed) == sorted(["a/garbage", f".staging/{stale_staging.name}"])
        assert (staging / "half.bin").read_bytes() == b"partial"
        assert (
            store.is_valid("b", fresh.key) and store.is_valid("a", "reused") and store.is_valid("a", "pinned")
        )
        # unregistered folders newer than the run's start are kept too
        other = store.staging_dir()
        assert store.gc(dry_run=True) == [] and other.exists()
    assert not Path(store.root, RUNS, "run-x" + LEASE_SUFFIX).exists()  # released
    removed = store.gc()  # the run ended without pinning anything: now it is garbage
    assert {"a/reused", "b/fresh", f".staging/{staging.name}", f".staging/{other.name}"} <= set(removed)
    assert store.exists("a", "pinned")


def test_lease_keeps_upstream_of_its_artifacts(store):
    up = publish(store, "a", "up")
    publish(store, "b", "down", upstream={"a": up.key})
    for stage, key in (("a", "up"), ("b", "down")):
        _age(store, stage, key, 2 * LEASE_SLACK_S + 60)
    with store.lease("run-y") as lease:
        lease.add([("b", "down")])
        assert store.gc() == []


def test_stale_lease_is_ignored_and_removed(store):
    publish(store, "a", "garbage")
    _age(store, "a", "garbage", 2 * LEASE_SLACK_S + 60)
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()  # a finished process: its pid is dead on this host
    lease = store.lease("crashed")
    lease.data["pid"] = proc.pid
    lease.add([("a", "garbage")])
    lease._write()
    (info,) = store.leases()
    assert info["stale"] and info["run_id"] == "crashed"
    assert sorted(store.gc()) == ["a/garbage", f"runs/crashed{LEASE_SUFFIX}"]
    assert store.leases() == []


def _foreign_lease(store: ArtifactStore, run_id: str, beat_age_s: float, artifact: tuple[str, str]) -> Path:
    """A lease written by a run on another machine of a shared store, last heartbeat ``beat_age_s`` ago."""
    path = Path(store.root, RUNS, run_id + LEASE_SUFFIX)
    path.parent.mkdir(exist_ok=True)
    t = time.time() - beat_age_s
    data = {"run_id": run_id, "pid": 1, "host": "another-machine", "started_ts": t - 3600, "heartbeat_ts": t}
    path.write_text(json.dumps({**data, "artifacts": [list(artifact)], "staging": [], "info": {}}))
    os.utime(path, (t, t))
    return path


def test_foreign_host_lease_protects_while_it_beats_and_expires_when_it_stops(store):
    publish(store, "a", "theirs")
    _age(store, "a", "theirs", 2 * LEASE_SLACK_S + 60)
    beating = _foreign_lease(store, "remote-live", 30.0, ("a", "theirs"))
    (info,) = store.leases()
    assert not info["stale"]  # another host's pid cannot be checked: its heartbeat is what counts
    assert store.gc() == [] and store.is_valid("a", "theirs")
    beating.unlink()
    _foreign_lease(store, "remote-dead", LEASE_EXPIRY_S + 60, ("a", "theirs"))
    (info,) = store.leases()
    assert info["stale"]  # its machine died mid-run: no heartbeat for longer than the expiry
    assert sorted(store.gc()) == ["a/theirs", f"runs/remote-dead{LEASE_SUFFIX}"]


def test_a_live_run_rewrites_its_lease_and_stops_when_released(store, monkeypatch):
    monkeypatch.setattr(store_module, "LEASE_HEARTBEAT_S", 0.05)
    with store.lease("beating") as lease:
        path = Path(lease.path)
        first = json.loads(path.read_text())["heartbeat_ts"]
        deadline = time.monotonic() + 10
        while json.loads(path.read_text())["heartbeat_ts"] == first and time.monotonic() < deadline:
            time.sleep(0.05)
        assert json.loads(path.read_text())["heartbeat_ts"] > first
    time.sleep(0.3)  # several beats later: a released lease is never written again
    assert not path.exists() and not lease._beat.is_alive()


def test_unreadable_lease_counts_as_live(store):
    publish(store, "a", "new")
    Path(store.root, RUNS).mkdir(exist_ok=True)
    Path(store.root, RUNS, "half" + LEASE_SUFFIX).write_text("{not json")
    assert store.gc() == []  # started "at its mtime" = now: everything here is newer


def test_pipeline_registers_while_running(toy_pipeline):
    make, _ = toy_pipeline
    pipe = make()
    seen: list[dict] = []
    spec = pipe.stages["t"]

    def run_and_look(ctx):
        seen.extend(pipe.store.leases())
        return spec.run(ctx)

    pipe.stages["t"] = type(spec)(**{**spec.__dict__, "run": run_and_look})
    res = pipe.run(["t"])["t"]
    (lease,) = seen
    assert lease["pid"] == os.getpid() and not lease["stale"]
    assert ["t", res.ref.key] in lease["artifacts"] and len(lease["staging"]) == 1
    assert pipe.store.leases() == []  # released at the end
