"""Fixtures built to the documented formats (tiny, synthetic)."""

from __future__ import annotations

import json

import pytest
import torch
from motion_fixtures import make_record

torch.set_num_threads(1)


@pytest.fixture
def record():
    return make_record()


@pytest.fixture
def deepmimic_fixture(tmp_path):
    """A 3-frame DeepMimic file with varying dt: root moves along DeepMimic +X, 1 m/s then 2 m/s."""
    frames = []
    for _k, (dt, x) in enumerate([(0.05, 0.0), (0.1, 0.05), (0.0, 0.25)]):
        f = (
            [dt, x, 0.85, 0.0, 1, 0, 0, 0]
            + [1, 0, 0, 0] * 2
            + [1, 0, 0, 0, 0.0, 1, 0, 0, 0, 1, 0, 0, 0, 0.0] * 2
        )
        frames.append(f)
    p = tmp_path / "humanoid3d_test.txt"
    p.write_text(json.dumps({"Loop": "none", "Frames": frames}))
    return p
