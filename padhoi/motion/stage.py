"""The ``motions`` stage: resolve the configured motion sources into 30 fps Z-up records.

Artifact layout::

    records/NNNNN_<source>_<clip>.npz   one MotionRecord each (padhoi.motion.record.read_records)
    index.json                          [{file, name, skeleton, num_frames, fps, duration_s, has_rotations,
                                          has_object, obj_id, task, text, source, source_name}, ...]
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from padhoi.motion.configuration_motion import MotionsConfig
from padhoi.motion.loaders import load_source, source_files
from padhoi.motion.record import MotionRecord, write_records
from padhoi.stage import StageContext, StageSpec


def resolve_motions(cfg: MotionsConfig, body_cfg=None, progress=None) -> list[MotionRecord]:
    """Load every source of ``cfg``; fill missing smpl22 joints by FK with the body model of ``body_cfg``."""
    body = None
    records: list[MotionRecord] = []
    for i, src in enumerate(cfg.sources):
        if progress is not None:
            progress(i / max(len(cfg.sources), 1), f"loading {src.name} ({src.kind})")
        if src.kind == "amass" and body_cfg is not None and body_cfg.backend == "smplx":
            from padhoi.body.kinematic import load_body_model

            body = body or load_body_model(body_cfg)
        for rec in load_source(src, body):
            if rec.num_frames < cfg.min_frames:
                continue
            if src.split != "auto":  # the source's own train/test split travels with its records
                rec = rec.replace(meta={**rec.meta, "split": src.split})
            if cfg.compute_joints and rec.skeleton == "smpl22" and rec.joints is None and rec.has_rotations:
                if body_cfg is None:
                    raise ValueError("motions.compute_joints=True needs the shared 'body' section to run FK")
                from padhoi.body.kinematic import load_body_model

                body = body or load_body_model(body_cfg)
                betas_fit = (
                    rec.betas is not None
                    and rec.betas.shape[0] == body.num_betas
                    and rec.meta.get("betas_model") in (None, getattr(body, "model_type", None))
                )
                rec = rec.replace(
                    joints=rec.fk_joints(body, betas=rec.betas if betas_fit else None),
                    meta={**rec.meta, "joints_from": f"fk:{body.backend_name}"},
                )
            records.append(rec)
    return records


def index_rows(records: list[MotionRecord], files) -> list[dict[str, Any]]:
    return [
        {
            "file": f"records/{p.name}",
            "name": r.name,
            "skeleton": r.skeleton,
            "num_frames": r.num_frames,
            "fps": r.fps,
            "duration_s": round(r.duration, 4),
            "has_rotations": r.has_rotations,
            "has_object": r.has_object,
            "obj_id": r.obj_id,
            "task": r.task,
            "text": r.text,
            "source": r.source,
            "source_name": r.meta.get("source_name", ""),
        }
        for r, p in zip(records, files, strict=False)
    ]


def run_motions(ctx: StageContext) -> dict[str, Any]:
    cfg: MotionsConfig = ctx.config  # type: ignore[assignment]
    body_cfg = ctx.shared.get("body")
    records = resolve_motions(cfg, body_cfg, ctx.progress)
    if not records:
        raise ValueError("motions: the configured sources produced no records; check motions.sources")
    files = write_records(ctx.out_dir / "records", records)
    rows = index_rows(records, files)
    (ctx.out_dir / "index.json").write_text(json.dumps(rows, indent=1))
    ctx.progress(1.0, f"{len(records)} records")
    per_source: dict[str, int] = {}
    for r in rows:
        per_source[r["source_name"]] = per_source.get(r["source_name"], 0) + 1
    return {
        "num_records": len(records),
        "num_frames": int(sum(r.num_frames for r in records)),
        "duration_s": round(float(sum(r.duration for r in records)), 3),
        "records_per_source": per_source,
        "num_with_object": int(sum(r.has_object for r in records)),
        "num_joints_only": int(sum(not r.has_rotations for r in records)),
    }


def motion_input_files(cfg: MotionsConfig) -> list[Path]:
    """Source files of every configured motion source (their contents join the artifact key)."""
    return [f for src in cfg.sources for f in source_files(src)]


MOTIONS_STAGE = StageSpec(
    name="motions",
    schema_version=1,
    config_section="motions",
    upstream=(),
    run=run_motions,
    description="Motion sources (DeepMimic, OMOMO, AMASS, demo clips) -> 30 fps Z-up MotionRecords + index",
    shared_sections=("body",),
    external_inputs=motion_input_files,  # type: ignore[arg-type]
)

__all__ = ["MOTIONS_STAGE", "resolve_motions", "run_motions"]
