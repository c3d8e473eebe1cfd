"""The ``shards`` stage: real clips (``motions``) ∪ refined sim episodes (``refine``) → HOI dataset.

Upstream: ``motions`` (real MotionRecords), ``refine`` (sim MotionRecords; may hold zero episodes or
be absent from ``ctx.inputs``), ``objects`` (catalog + BPS). Shared section ``body`` builds the FK
model, only when some record lacks joint positions. Output layout: ``padhoi.dataset.store``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from padhoi.dataset.build import build_dataset
from padhoi.dataset.configuration_dataset import ShardsConfig
from padhoi.stage import StageContext, StageSpec


def _read_records(folder: Path) -> list[Any]:
    """MotionRecords of an artifact folder: ``<folder>/records/`` (motions, retarget, refine layout)
    or the folder itself; ``[]`` when it holds none."""
    from padhoi.motion.record import read_records

    sub = folder / "records"
    return list(read_records(sub if sub.is_dir() else folder))


def _make_fk(body_config: Any):
    """``fk(record) -> (T, 24, 3)`` with the shared body model (built on first use)."""
    model = None

    def fk(rec: Any) -> np.ndarray:
        nonlocal model
        import torch

        from padhoi.body.kinematic import load_body_model
        from padhoi.geometry.rotations import quat_to_matrix

        if model is None:
            if body_config is None:
                raise ValueError("shards: a record lacks joints and no shared 'body' section was given")
            model = load_body_model(body_config)
        betas = getattr(rec, "betas", None)
        out = model.forward(
            torch.as_tensor(np.asarray(rec.root_trans, np.float64)),
            torch.as_tensor(quat_to_matrix(np.asarray(rec.root_rot, np.float64))),
            torch.as_tensor(quat_to_matrix(np.asarray(rec.local_rot, np.float64))),
            None if betas is None else torch.as_tensor(np.asarray(betas, np.float64)),
        )
        return out.joints.detach().cpu().numpy().astype(np.float64)

    return fk


def run_shards(ctx: StageContext) -> dict[str, Any]:
    """Build the dataset into ``ctx.out_dir``; returns counts and quality figures."""
    cfg = ctx.config
    if not isinstance(cfg, ShardsConfig):
        cfg = ShardsConfig.model_validate(cfg.model_dump() if hasattr(cfg, "model_dump") else cfg)
    if "objects" not in ctx.inputs:
        raise ValueError("shards: upstream 'objects' is missing from the stage inputs")
    sources = []
    for name in ("motions", cfg.sim_stage):  # real clips, then the simulated episodes (refined or coarse)
        folder = ctx.inputs.get(name)
        if folder is None:
            continue
        sources.append((name, ctx.upstream_keys.get(name, ""), _read_records(Path(folder))))
    figures = build_dataset(
        sources,
        ctx.inputs["objects"],
        ctx.out_dir,
        cfg,
        fk=_make_fk(ctx.shared.get("body")),
        progress=ctx.progress,
    )
    return figures


SHARDS_STAGE = StageSpec(
    name="shards",
    schema_version=1,
    config_section="shards",
    upstream=("motions", "retarget", "refine", "objects"),
    run=run_shards,
    description="Zarr v3 episode store + Parquet manifest + splits + normalisation stats (real ∪ sim).",
    shared_sections=("body",),
)
