"""Synthetic fixtures for the dataset tests: motion records (contract of padhoi.motion.record) and an
objects artifact folder (catalog.json + bps.npy)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from padhoi.geometry.rotations import axis_angle_to_quat, yaw_quat


@dataclass
class FakeRecord:
    """Mirror of MotionRecord's contract fields (ARCHITECTURE.md)."""

    name: str
    fps: float
    skeleton: str
    root_trans: np.ndarray
    root_rot: np.ndarray | None
    local_rot: np.ndarray | None
    betas: np.ndarray | None = None
    joints: np.ndarray | None = None
    obj_id: str | None = None
    obj_trans: np.ndarray | None = None
    obj_rot: np.ndarray | None = None
    contacts: np.ndarray | None = None
    text: str = ""
    task: str = ""
    source: str = "real"
    meta: dict[str, Any] = field(default_factory=dict)


OBJECTS = [("box_a", "box", "seen"), ("box_b", "box", "seen"), ("chair_a", "chair", "seen"),
           ("table_u", "table", "unseen"), ("omomo_largebox", "box", "seen")]


def make_record(rng: np.random.Generator, name: str, length: int, obj_id: str, source: str = "real",
                task: str = "carry", yaw: float = 0.3, with_joints: bool = True) -> FakeRecord:
    t = np.arange(length) / 30.0
    root = np.stack([1.0 + 0.5 * t, -0.5 + 0.2 * t, 0.9 + 0.01 * np.sin(t)], -1)
    yaws = yaw + 0.2 * np.sin(t)
    root_rot = yaw_quat(yaws)
    local = axis_angle_to_quat(0.2 * rng.normal(size=(length, 21, 3)))
    joints = root[:, None, :] + 0.3 * rng.normal(size=(length, 24, 3)) if with_joints else None
    obj_t = root + np.array([0.4, 0.0, -0.3])
    obj_q = yaw_quat(yaws * 0.5)
    contacts = rng.random((length, 2)) > 0.5
    text = f"A person does {task} with {obj_id}."
    return FakeRecord(name=name, fps=30.0, skeleton="smpl22", root_trans=root, root_rot=root_rot, local_rot=local,
                      joints=joints, obj_id=obj_id, obj_trans=obj_t, obj_rot=obj_q, contacts=contacts, text=text,
                      task=task, source=source, meta={"success": True} if source == "sim" else {})


@pytest.fixture
def objects_dir(tmp_path: Path) -> Path:
    d = tmp_path / "objects"
    d.mkdir()
    rng = np.random.default_rng(1)
    catalog = [{"object_id": o, "family": f, "split": s, "params": {}, "primitives": [], "mass_kg": 1.0,
                "friction": 0.8, "extents": [0.4, 0.4, 0.4], "mesh": f"meshes/{o}.obj", "sdf_kind": "boxes"}
               for o, f, s in OBJECTS]
    (d / "catalog.json").write_text(json.dumps(catalog))
    np.save(d / "bps.npy", rng.normal(size=(len(OBJECTS), 1024, 3)).astype(np.float32))
    return d


@pytest.fixture
def records() -> list[FakeRecord]:
    rng = np.random.default_rng(0)
    recs = [make_record(rng, "real_long", 250, "omomo_largebox"), make_record(rng, "real_short", 45, "box_a"),
            make_record(rng, "real_chair", 130, "chair_a", task="sit"),
            make_record(rng, "real_unseen", 140, "table_u", task="carry"),
            make_record(rng, "real_mid", 121, "box_b")]
    recs += [make_record(rng, f"sim_{i}", 90 + 20 * i, ["box_a", "box_b", "chair_a", "table_u"][i % 4], source="sim",
                         task=["carry", "carry", "sit", "climb"][i % 4]) for i in range(8)]
    # records the stage must skip
    recs.append(FakeRecord(name="joint_only_climb", fps=30.0, skeleton="smpl22", root_trans=np.zeros((60, 3)),
                           root_rot=None, local_rot=None, joints=np.zeros((60, 24, 3)), obj_id="box_a",
                           obj_trans=np.zeros((60, 3)), obj_rot=np.tile([1.0, 0, 0, 0], (60, 1))))
    recs.append(FakeRecord(name="no_object_walk", fps=30.0, skeleton="smpl22", root_trans=np.zeros((60, 3)),
                           root_rot=np.tile([1.0, 0, 0, 0], (60, 1)), local_rot=np.tile([1.0, 0, 0, 0], (60, 21, 1))))
    return recs


@pytest.fixture
def library_dir(tmp_path: Path) -> Path:
    """A real (tiny) objects artifact from padhoi.objects: box_000, box_001, chair_000 seen; table_000 unseen."""
    from padhoi.objects.configuration_objects import ObjectsConfig
    from padhoi.objects.library import build_library, write_library

    cfg = ObjectsConfig.model_validate({"boxes": {"count": 2}, "tables": {"count": 1}, "chairs": {"count": 1},
                                        "platforms": {"count": 0}, "unseen": {"families": ["table"]},
                                        "bps_surface_samples": 2000, "include_omomo_largebox": False})
    d = tmp_path / "library"
    write_library(build_library(cfg), d)
    return d
