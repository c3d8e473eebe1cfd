"""Pose helpers for the physics tests."""

from __future__ import annotations

import numpy as np


def hold_pose(spec, squeeze_deg: float, flex_deg: float = -90.0) -> np.ndarray:
    """Arms straight forward (shoulder flexion), swung inward by ``squeeze_deg`` (shoulder x hinge)."""
    q = spec.default_pose.copy()
    n = spec.joint_names
    q[n.index("left_upper_arm_y")] = np.deg2rad(flex_deg)
    q[n.index("right_upper_arm_y")] = np.deg2rad(flex_deg)
    q[n.index("left_upper_arm_x")] = np.deg2rad(-squeeze_deg)
    q[n.index("right_upper_arm_x")] = np.deg2rad(squeeze_deg)
    return q
