"""Tiny records for the body-mesh render tests."""

from __future__ import annotations

import numpy as np


def tpose_record(frames: int = 8, name: str = "tpose_walk"):
    """A T-pose body (facing +X) stepping 2 cm per frame along +X, pelvis 0.92 m high, with a box 0.5 m in
    front of it; no hand contact on the first half of the frames, the left hand on frame ``frames // 2``, both
    after that."""
    from padhoi.motion.record import MotionRecord

    t = np.arange(frames, dtype=np.float64)
    ident = np.tile([1.0, 0.0, 0.0, 0.0], (frames, 1))
    contacts = np.zeros((frames, 2), bool)
    contacts[frames // 2 :, 0] = True
    contacts[frames // 2 + 1 :, 1] = True
    return MotionRecord(
        name=name,
        fps=30.0,
        skeleton="smpl22",
        root_trans=np.stack([0.02 * t, 0 * t, 0.92 + 0 * t], 1),
        root_rot=ident,
        local_rot=np.tile([1.0, 0.0, 0.0, 0.0], (frames, 21, 1)),
        obj_id="box_test",
        obj_trans=np.stack([0.02 * t + 0.5, 0 * t, 0.9 + 0 * t], 1),
        obj_rot=ident,
        contacts=contacts,
        text="a person stands in a T-pose",
        task="carry",
    )
