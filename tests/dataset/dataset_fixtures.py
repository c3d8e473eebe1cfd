"""Synthetic HOI motion records (real MotionRecord) for the dataset tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from padhoi.geometry.rotations import axis_angle_to_quat, yaw_quat
from padhoi.motion.record import MotionRecord

OBJECTS = [
    ("box_a", "box", "seen"),
    ("box_b", "box", "seen"),
    ("chair_a", "chair", "seen"),
    ("table_u", "table", "unseen"),
    ("omomo_largebox", "box", "seen"),
]


def make_record(
    rng: np.random.Generator,
    name: str,
    length: int,
    obj_id: str,
    source: str = "real",
    task: str = "carry",
    yaw: float = 0.3,
    with_joints: bool = True,
) -> MotionRecord:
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
    return MotionRecord(
        name=name,
        fps=30.0,
        skeleton="smpl22",
        root_trans=root,
        root_rot=root_rot,
        local_rot=local,
        joints=joints,
        obj_id=obj_id,
        obj_trans=obj_t,
        obj_rot=obj_q,
        contacts=contacts,
        text=text,
        task=task,
        source=source,
        meta={"success": True} if source == "sim" else {},
    )


def run_shards_stage(
    out_dir: Path, inputs: dict[str, Path], upstream_keys: dict[str, str], **config: Any
) -> dict[str, Any]:
    """Run the shards stage into ``out_dir`` (created) on the given upstream folders; ``config`` overrides the small
    ``ShardsConfig(chunk_frames=64, shard_frames=128)``. Returns the stage's figures."""
    from padhoi.dataset.configuration_dataset import ShardsConfig
    from padhoi.dataset.stage import SHARDS_STAGE
    from padhoi.stage import StageContext

    out_dir.mkdir(parents=True, exist_ok=True)
    ctx = StageContext(
        config=ShardsConfig(chunk_frames=64, shard_frames=128, **config),
        out_dir=out_dir,
        inputs=inputs,
        upstream_keys=upstream_keys,
    )
    return SHARDS_STAGE.run(ctx)
