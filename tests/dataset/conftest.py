"""Synthetic fixtures for the dataset tests: motion records (padhoi.motion.record) and an objects
artifact folder (catalog.json + bps.npy)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from dataset_fixtures import OBJECTS, make_record

from padhoi.motion.record import MotionRecord


@pytest.fixture
def objects_dir(tmp_path: Path) -> Path:
    d = tmp_path / "objects"
    d.mkdir()
    rng = np.random.default_rng(1)
    catalog = [
        {
            "object_id": o,
            "family": f,
            "split": s,
            "params": {},
            "primitives": [],
            "mass_kg": 1.0,
            "friction": 0.8,
            "extents": [0.4, 0.4, 0.4],
            "mesh": f"meshes/{o}.obj",
            "sdf_kind": "boxes",
        }
        for o, f, s in OBJECTS
    ]
    (d / "catalog.json").write_text(json.dumps(catalog))
    np.save(d / "bps.npy", rng.normal(size=(len(OBJECTS), 1024, 3)).astype(np.float32))
    return d


@pytest.fixture
def records() -> list:
    rng = np.random.default_rng(0)
    recs = [
        make_record(rng, "real_long", 250, "omomo_largebox"),
        make_record(rng, "real_short", 45, "box_a"),
        make_record(rng, "real_chair", 130, "chair_a", task="sit"),
        make_record(rng, "real_unseen", 140, "table_u", task="carry"),
        make_record(rng, "real_mid", 121, "box_b"),
    ]
    recs += [
        make_record(
            rng,
            f"sim_{i}",
            90 + 20 * i,
            ["box_a", "box_b", "chair_a", "table_u"][i % 4],
            source="sim",
            task=["carry", "carry", "sit", "climb"][i % 4],
        )
        for i in range(8)
    ]
    # records the stage must skip
    recs.append(
        MotionRecord(
            name="joint_only_climb",
            fps=30.0,
            skeleton="smpl22",
            root_trans=np.zeros((60, 3)),
            root_rot=None,
            local_rot=None,
            joints=np.zeros((60, 24, 3)),
            obj_id="box_a",
            obj_trans=np.zeros((60, 3)),
            obj_rot=np.tile([1.0, 0, 0, 0], (60, 1)),
        )
    )
    recs.append(
        MotionRecord(
            name="no_object_walk",
            fps=30.0,
            skeleton="smpl22",
            root_trans=np.zeros((60, 3)),
            root_rot=np.tile([1.0, 0, 0, 0], (60, 1)),
            local_rot=np.tile([1.0, 0, 0, 0], (60, 21, 1)),
        )
    )
    return recs


@pytest.fixture
def library_dir(tmp_path: Path) -> Path:
    """A real (tiny) objects artifact from padhoi.objects: box_000, box_001, chair_000 seen; table_000 unseen."""
    from padhoi.objects.configuration_objects import ObjectsConfig
    from padhoi.objects.library import build_library, write_library

    cfg = ObjectsConfig.model_validate(
        {
            "boxes": {"count": 2},
            "tables": {"count": 1},
            "chairs": {"count": 1},
            "platforms": {"count": 0},
            "unseen": {"families": ["table"]},
            "bps_surface_samples": 2000,
            "include_omomo_largebox": False,
        }
    )
    d = tmp_path / "library"
    write_library(build_library(cfg), d)
    return d
