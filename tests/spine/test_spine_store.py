"""Artifact store: publish, verify, atomicity, lineage, gc, fsspec roots."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from storage import ArtifactCorruptError, ArtifactStore, artifact_key, canonical_json


def _publish(store: ArtifactStore, stage: str, key: str, payload: bytes = b"hello", upstream=None):
    staging = store.staging_dir()
    (staging / "data.bin").write_bytes(payload)
    (staging / "sub").mkdir()
    (staging / "sub" / "x.txt").write_text("x")
    return store.publish(
        staging,
        stage=stage,
        key=key,
        schema_version=1,
        config={"a": 1},
        upstream=upstream or {},
        code_version="abc",
        figures={"n": 2},
    )


def test_canonical_json_is_order_and_spelling_independent():
    assert canonical_json({"b": 1.0, "a": [1, 2]}) == canonical_json({"a": [1, 2], "b": 1})
    k1 = artifact_key("s", 1, {"x": 1}, {"u2": "k2", "u1": "k1"}, "cv")
    k2 = artifact_key("s", 1, {"x": 1}, {"u1": "k1", "u2": "k2"}, "cv")
    assert k1 == k2 and len(k1) == 64
    assert artifact_key("s", 2, {"x": 1}, {}, "cv") != artifact_key("s", 1, {"x": 1}, {}, "cv")
    with pytest.raises(ValueError):
        canonical_json({"x": float("nan")})


def test_publish_verify_and_flipped_byte(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    ref = _publish(store, "objects", "k" * 64)
    assert store.exists("objects", ref.key) and store.verify("objects", ref.key) == []
    man = store.manifest("objects", ref.key)
    assert set(man.files) == {"data.bin", "sub/x.txt"} and man.figures == {"n": 2}
    path = Path(store.artifact_path("objects", ref.key)) / "data.bin"
    data = bytearray(path.read_bytes())
    data[0] ^= 0x01  # flip one bit, same size
    path.write_bytes(bytes(data))
    problems = store.verify("objects", ref.key)
    assert problems and "sha256" in problems[0]
    assert store.verify("objects", ref.key, deep=False) == []  # size-only check cannot see it
    with pytest.raises(ArtifactCorruptError):
        store.open_local(ref)
    path.unlink()
    assert "missing file data.bin" in store.verify("objects", ref.key)


def test_crash_during_stage_leaves_nothing_visible(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    staging = store.staging_dir()
    (staging / "half.bin").write_bytes(b"partial")
    # the process "dies" here: nothing was published
    assert not store.exists("objects", "deadbeef")
    assert store.list() == []
    removed = store.gc()
    assert any(r.startswith(".staging/") for r in removed)
    assert not staging.exists()


def test_republish_replaces_corrupt_copy(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    ref = _publish(store, "s", "k1")
    (Path(store.artifact_path("s", "k1")) / "data.bin").write_bytes(b"junk!")
    assert store.verify("s", "k1")
    _publish(store, "s", "k1")
    assert store.verify("s", ref.key) == []


def test_lineage_find_and_gc(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    a = _publish(store, "a", "a1" * 32)
    b = _publish(store, "b", "b1" * 32, upstream={"a": a.key})
    _publish(store, "a", "a2" * 32)  # unreferenced
    store.record_run("run1", {"b": b})
    tree = store.lineage("b", b.key)
    assert tree["upstream"][0]["key"] == a.key
    assert store.find("b/b1b1").key == b.key
    with pytest.raises(ValueError):
        _publish(store, "a", "a1ff" + "0" * 60)
        store.find("a1")
    removed = store.gc(dry_run=True)
    assert "a/" + "a2" * 32 in removed and "a/" + a.key not in removed
    store.gc()
    assert store.exists("a", a.key) and store.exists("b", b.key) and not store.exists("a", "a2" * 32)


def test_fsspec_memory_root(tmp_path):
    store = ArtifactStore("memory://padhoi-test-store", cache_dir=tmp_path / "cache")
    ref = _publish(store, "objects", "m" * 64)
    assert store.verify("objects", ref.key) == []
    local = store.open_local(ref)
    assert (local / "data.bin").read_bytes() == b"hello"
    assert (local / "manifest.json").exists()
    assert [m.key for m in store.list()] == [ref.key]


def test_reserved_manifest_name(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    staging = store.staging_dir()
    (staging / "manifest.json").write_text("{}")
    with pytest.raises(ValueError, match="reserved"):
        store.publish(staging, stage="s", key="k", schema_version=1, config={}, upstream={}, code_version="c")
    assert os.path.isdir(staging)
