"""Fixtures built to the documented formats (tiny, synthetic)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

torch.set_num_threads(1)


def make_record(t=20, fps=30.0, name="clip", with_obj=True):
    from padhoi.geometry import rotations as rot
    from padhoi.motion.record import MotionRecord

    rng = np.random.default_rng(0)
    return MotionRecord(
        name=name, fps=fps, skeleton="smpl22", root_trans=np.cumsum(rng.normal(size=(t, 3)) * 0.01, 0) + [0, 0, 0.9],
        root_rot=rot.axis_angle_to_quat(rng.normal(scale=0.3, size=(t, 3))),
        local_rot=rot.axis_angle_to_quat(rng.normal(scale=0.3, size=(t, 21, 3))),
        joints=rng.normal(size=(t, 24, 3)), obj_id="box" if with_obj else None,
        obj_trans=rng.normal(size=(t, 3)) if with_obj else None,
        obj_rot=rot.axis_angle_to_quat(rng.normal(size=(t, 3))) if with_obj else None,
        contacts=rng.random((t, 2)) > 0.5, text="a clip", task="carry",
    )


@pytest.fixture
def record():
    return make_record()


@pytest.fixture
def deepmimic_fixture(tmp_path):
    """A 3-frame DeepMimic file with varying dt: root moves along DeepMimic +X, 1 m/s then 2 m/s."""
    frames = []
    for k, (dt, x) in enumerate([(0.05, 0.0), (0.1, 0.05), (0.0, 0.25)]):
        f = [dt, x, 0.85, 0.0, 1, 0, 0, 0] + [1, 0, 0, 0] * 2 + [1, 0, 0, 0, 0.0, 1, 0, 0, 0, 1, 0, 0, 0, 0.0] * 2
        frames.append(f)
    p = tmp_path / "humanoid3d_test.txt"
    p.write_text(json.dumps({"Loop": "none", "Frames": frames}))
    return p
