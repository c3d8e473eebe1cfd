"""A missing, unparsable or schema-invalid manifest is corruption: verify fails and names it, ls/gc list it
without crashing, and a stage that finds its artifact so recomputes it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from faults_fixtures import publish
from typer.testing import CliRunner

from flows.cli import app
from storage import ArtifactCorruptError
from storage.store import MANIFEST

runner = CliRunner()


def _cli(*args: str, root: str):
    res = runner.invoke(app, ["artifacts", *args, "-c", "smoke", "--set", f"store.root={root}"])
    return res, " ".join(res.output.split())


def _schema_invalid(path: Path) -> None:
    man = json.loads(path.read_text())
    man["files"] = "not a dict"
    del man["code_version"]
    path.write_text(json.dumps(man))


BREAKS = {
    "schema": _schema_invalid,
    "json": lambda p: p.write_text("{truncated"),
    "deleted": lambda p: p.unlink(),
}


@pytest.mark.parametrize("how", sorted(BREAKS))
def test_verify_ls_gc_report_a_broken_manifest(store, how):
    good = publish(store, "a", "good")
    publish(store, "a", "broken")
    store.record_run("run1", {"a": good})
    BREAKS[how](Path(store.artifact_path("a", "broken")) / MANIFEST)
    problems = store.verify_all()
    assert problems["a/good"] == [] and problems["a/broken"]
    if how == "schema":
        assert "manifest schema" in problems["a/broken"][0] and "files" in problems["a/broken"][0]
    res, out = _cli("verify", root=store.root)
    assert res.exit_code == 1, res.output
    assert "FAIL a/broken" in out and "ok a/good" in out and "1 ok, 1 failed" in out
    res, out = _cli("verify", "a/bro", root=store.root)
    assert res.exit_code == 1 and "FAIL a/broken" in out
    res, out = _cli("ls", root=store.root)
    assert res.exit_code == 0 and "CORRUPT" in out and "broken" in out and "good" in out
    assert [m.key for m in store.list()] == ["good"]
    assert store.gc() == ["a/broken"] and store.is_valid("a", "good")


def test_pinned_artifact_with_broken_manifest_does_not_crash_gc(store):
    up = publish(store, "a", "up")
    down = publish(store, "b", "down", upstream={"a": up.key})
    store.record_run("run1", {"b": down})
    _schema_invalid(Path(store.artifact_path("b", "down")) / MANIFEST)
    assert store.gc() == ["a/up"]  # its upstream is unknown now; the corrupt one is recomputed later
    with pytest.raises(ArtifactCorruptError, match="manifest schema"):
        store.manifest("b", "down")


@pytest.mark.parametrize("how", sorted(BREAKS))
def test_stage_recomputes_an_artifact_with_a_broken_manifest(toy_pipeline, how):
    make, calls = toy_pipeline
    first = make().run(["t"])["t"]
    assert first.status == "computed" and calls["t"] == 1
    store = make().store
    BREAKS[how](Path(store.artifact_path("t", first.ref.key)) / MANIFEST)
    again = make().run(["t"])["t"]
    assert again.status == "computed" and calls["t"] == 2 and again.ref.key == first.ref.key
    assert store.verify("t", first.ref.key) == [] and store.manifest("t", first.ref.key).figures == {"n": 2}
    assert make().run(["t"])["t"].status == "reused"


def test_corrupt_run_record_makes_gc_refuse(store):
    publish(store, "a", "k")
    Path(store.root, "runs").mkdir()
    Path(store.root, "runs", "r.json").write_text("[1, 2")
    res, out = _cli("gc", root=store.root)
    assert res.exit_code == 2 and "run record is unreadable" in out and "r.json" in out
    assert store.exists("a", "k")
