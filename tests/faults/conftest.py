"""Fixtures for the fault tests: tiny artifact stores (real ``ArtifactStore``), a toy stage, a tiny
HOI dataset folder built with ``padhoi.dataset.build.build_dataset``."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from padhoi.pipeline import PadhoiConfig, Pipeline
from padhoi.stage import StageContext, StageSpec
from storage import ArtifactStore


def _dataset_fixtures():
    """``tests/dataset/dataset_fixtures.py`` (synthetic MotionRecords), imported by path."""
    if "dataset_fixtures" in sys.modules:
        return sys.modules["dataset_fixtures"]
    path = Path(__file__).resolve().parents[1] / "dataset" / "dataset_fixtures.py"
    spec = importlib.util.spec_from_file_location("dataset_fixtures", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["dataset_fixtures"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def store(tmp_path: Path) -> ArtifactStore:
    return ArtifactStore(tmp_path / "store")


@pytest.fixture
def user_files(tmp_path: Path) -> dict[Path, bytes]:
    """A project folder with the user's own files (what a wrong store root points at)."""
    root = tmp_path / "project"
    files = {
        root / "README.md": b"# my project\n",
        root / "src" / "main.py": b"print('hi')\n",
        root / "data" / "run1" / "frames.bin": b"\x00\x01\x02",
        root / "notes" / "todo" / "list.txt": b"buy milk\n",
    }
    for p, data in files.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    return files


@pytest.fixture
def toy_pipeline(tmp_path: Path):
    """(make_pipeline, calls): one toy stage ``t`` (reads the ``schedule`` section) on a tmp store."""
    calls = {"t": 0}

    def run_t(ctx: StageContext) -> dict:
        calls["t"] += 1
        (ctx.out_dir / "t.json").write_text(json.dumps({"cron": ctx.config.dataset_cron}))
        return {"n": calls["t"]}

    stages = {"t": StageSpec("t", 1, "schedule", (), run_t)}

    def make() -> Pipeline:
        cfg = PadhoiConfig.model_validate({"store": {"root": str(tmp_path / "store")}})
        return Pipeline(cfg, stages=stages)

    return make, calls


@pytest.fixture
def tiny_dataset(tmp_path: Path) -> Path:
    """A built dataset folder (store.zarr + manifest files) of 4 episodes, shards of 64 frames."""
    from padhoi.dataset.build import build_dataset
    from padhoi.dataset.configuration_dataset import ShardsConfig, SplitConfig

    fx = _dataset_fixtures()
    objects = tmp_path / "objects"
    objects.mkdir()
    catalog = [
        {"object_id": o, "family": f, "split": s, "extents": [0.4, 0.4, 0.4]} for o, f, s in fx.OBJECTS
    ]
    (objects / "catalog.json").write_text(json.dumps(catalog))
    np.save(
        objects / "bps.npy", np.random.default_rng(1).normal(size=(len(catalog), 1024, 3)).astype(np.float32)
    )
    rng = np.random.default_rng(0)
    records = [
        fx.make_record(rng, f"rec_{i}", 50 + 16 * i, ["box_a", "box_b", "chair_a"][i % 3]) for i in range(4)
    ]
    cfg = ShardsConfig(chunk_frames=32, shard_frames=64, split=SplitConfig(seed=1, val_fraction=0.25))
    out = tmp_path / "ds"
    build_dataset([("motions", "kmot", records)], objects, out, cfg, sdf=None)
    return out
