"""Artifact references a person can type: stage:latest, stage:prefix, a bare prefix, or a folder."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "faults"))
from faults_fixtures import publish  # noqa: E402

from padhoi.artifacts import artifact_folder  # noqa: E402
from storage import ArtifactStore  # noqa: E402


def test_references_resolve_to_the_artifact_and_name_mismatches(tmp_path, monkeypatch):
    store = ArtifactStore(tmp_path / "store")
    old = publish(store, "objects", "aa11" + "0" * 60)
    time.sleep(0.01)
    new = publish(store, "objects", "bb22" + "0" * 60)
    publish(store, "shards", "cc33" + "0" * 60)
    assert store.resolve("objects:latest") == new
    assert (
        store.resolve("objects:aa11")
        == old
        == store.resolve("aa11", "objects")
        == store.resolve("objects/aa")
    )
    with pytest.raises(ValueError, match="names a 'objects' artifact; this option takes a 'shards' one"):
        store.resolve("objects:latest", "shards")
    with pytest.raises(ValueError, match="is a 'shards' artifact"):
        store.resolve("cc33", "objects")
    with pytest.raises(FileNotFoundError, match="make one with `padhoi stage diffusion`"):
        store.resolve("diffusion:latest")
    monkeypatch.setenv("PADHOI_STORE", str(tmp_path / "store"))
    assert artifact_folder("objects:latest", "objects") == Path(store.artifact_path("objects", new.key))
    assert artifact_folder(tmp_path, "objects") == tmp_path  # a folder is taken as is
    with pytest.raises(FileNotFoundError, match="does not exist; give a folder, objects:latest"):
        artifact_folder("./no/such/folder", "objects")
