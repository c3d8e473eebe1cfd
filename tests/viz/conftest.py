"""Fixtures of the body-mesh render tests: the shared anny build and an empty artifact store."""

from __future__ import annotations

import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def anny_body():
    """The anny SMPL-22 body, built once into BodyConfig().cache_dir (first build ~1 min, ~1.7 GB).
    Fails (does not skip) when the build cannot happen."""
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.body.kinematic import load_body_model

    return load_body_model(BodyConfig())


@pytest.fixture
def empty_store(tmp_path, monkeypatch):
    """An empty artifact store as $PADHOI_STORE, so no objects artifact is found (placeholder cube)."""
    store = tmp_path / "store"
    store.mkdir()
    monkeypatch.setenv("PADHOI_STORE", str(store))
    return store
