"""The store owns only its own root: empty or foreign roots are refused, old stores adopted, keep-runs >= 1."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from faults_fixtures import assert_untouched, publish
from typer.testing import CliRunner

from flows.cli import app
from storage import ArtifactStore, NotAStoreError
from storage.store import MARKER

runner = CliRunner()


def _cli(*args: str, root: str):
    return runner.invoke(app, ["artifacts", *args, "-c", "smoke", "--set", f"store.root={root}"])


@pytest.mark.parametrize("command", [["gc"], ["gc", "--keep-runs", "1"], ["verify"], ["ls"]])
def test_empty_root_is_refused_and_deletes_nothing(user_files, tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path / "project")  # an empty root used to mean "the current folder"
    res = _cli(*command, root="")
    assert res.exit_code == 2, res.output
    assert "store root is empty" in res.output and "store.root" in res.output
    assert_untouched(user_files)
    with pytest.raises(NotAStoreError, match="store root is empty"):
        ArtifactStore("  ")


@pytest.mark.parametrize("command", [["gc"], ["verify"], ["ls"]])
def test_non_store_folder_is_refused(user_files, tmp_path, command):
    root = tmp_path / "project"
    res = _cli(*command, root=str(root))
    assert res.exit_code == 2, res.output
    flat = " ".join(res.output.split())
    assert "is not an artifact store" in flat and "README.md" in flat and "store.root" in flat
    assert_untouched(user_files)
    assert not (root / MARKER).exists() and not (root / ".staging").exists()


def test_writes_refuse_a_non_store_folder(user_files, tmp_path):
    store = ArtifactStore(tmp_path / "project")
    for write in (store.staging_dir, lambda: store.record_run("r", {}), store.lease, store.gc):
        with pytest.raises(NotAStoreError, match=r"project is not an artifact store"):
            write()
    assert_untouched(user_files)
    assert sorted(p.name for p in (tmp_path / "project").iterdir()) == ["README.md", "data", "notes", "src"]


def test_folders_only_without_store_evidence_are_refused(tmp_path):
    (tmp_path / "photos" / "2020").mkdir(parents=True)
    with pytest.raises(NotAStoreError, match="no manifest, run record or staging folder"):
        ArtifactStore(tmp_path).gc()
    assert (tmp_path / "photos" / "2020").is_dir()


def test_new_store_gets_a_marker_and_old_store_is_adopted(tmp_path):
    store = ArtifactStore(tmp_path / "s")
    with pytest.raises(NotAStoreError, match="empty or missing"):
        store.gc()  # nothing there yet: not a store, nothing created
    assert not (tmp_path / "s").exists()
    ref = publish(store, "a", "k1")
    marker = json.loads((tmp_path / "s" / MARKER).read_text())
    assert marker["format"] == "padhoi-artifact-store" and marker["version"] == 1
    store.record_run("run1", {"a": ref})
    (tmp_path / "s" / MARKER).unlink()  # a store written before the marker existed
    old = ArtifactStore(tmp_path / "s")
    assert old.gc() == [] and old.exists("a", "k1")
    assert json.loads((tmp_path / "s" / MARKER).read_text())["adopted"] is True


def test_marker_of_a_newer_format_is_refused(tmp_path):
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / MARKER).write_text(json.dumps({"format": "padhoi-artifact-store", "version": 99}))
    with pytest.raises(NotAStoreError, match="version 99"):
        ArtifactStore(tmp_path / "s").gc()


@pytest.mark.parametrize("n", ["0", "-1"])
def test_keep_runs_must_be_positive(store, n):
    publish(store, "a", "k1")
    res = _cli("gc", "--keep-runs", n, root=store.root)
    assert res.exit_code == 2 and f"--keep-runs must be >= 1 (got {n})" in res.output
    with pytest.raises(ValueError, match="keep_runs must be >= 1"):
        store.gc(keep_runs=int(n))
    assert store.exists("a", "k1")


def test_cli_gc_on_a_store_still_works(store):
    a = publish(store, "a", "k1")
    publish(store, "a", "k2")
    store.record_run("run1", {"a": a})
    res = _cli("gc", root=store.root)
    assert res.exit_code == 0, res.output
    assert (
        "removed a/k2" in res.output and store.exists("a", "k1") and not Path(store.root, "a", "k2").exists()
    )
