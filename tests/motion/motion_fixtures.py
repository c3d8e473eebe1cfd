"""Tiny synthetic motion records built to the documented format (shared by motion tests)."""

from __future__ import annotations

import numpy as np


def make_record(t=20, fps=30.0, name="clip", with_obj=True):
    from padhoi.geometry import rotations as rot
    from padhoi.motion.record import MotionRecord

    rng = np.random.default_rng(0)
    return MotionRecord(
        name=name,
        fps=fps,
        skeleton="smpl22",
        root_trans=np.cumsum(rng.normal(size=(t, 3)) * 0.01, 0) + [0, 0, 0.9],
        root_rot=rot.axis_angle_to_quat(rng.normal(scale=0.3, size=(t, 3))),
        local_rot=rot.axis_angle_to_quat(rng.normal(scale=0.3, size=(t, 21, 3))),
        joints=rng.normal(size=(t, 24, 3)),
        obj_id="box" if with_obj else None,
        obj_trans=rng.normal(size=(t, 3)) if with_obj else None,
        obj_rot=rot.axis_angle_to_quat(rng.normal(size=(t, 3))) if with_obj else None,
        contacts=rng.random((t, 2)) > 0.5,
        text="a clip",
        task="carry",
    )
