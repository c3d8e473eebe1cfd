"""The `objects` stage: build the object library and write the artifact (ARCHITECTURE.md "Objects artifact")."""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from padhoi.objects.configuration_objects import ObjectsConfig
from padhoi.objects.library import build_library, omomo_largebox_path, write_library
from padhoi.stage import StageContext, StageSpec


def run_objects_stage(ctx: StageContext) -> dict[str, Any]:
    """Build all procedural + real objects of ``ctx.config`` into ``ctx.out_dir``; return figures."""
    config = (
        ctx.config
        if isinstance(ctx.config, ObjectsConfig)
        else ObjectsConfig.model_validate(ctx.config.model_dump())
    )
    start = time.perf_counter()
    library = build_library(config, progress=lambda f, m: ctx.progress(0.95 * f, m))
    ctx.progress(0.95, "objects: writing files")
    write_library(library, ctx.out_dir)
    ctx.progress(1.0, "objects: done")
    by_family_split = Counter(f"{a.family}/{a.split}" for a in library)
    return {
        "objects": len(library),
        "per_family": dict(sorted(Counter(a.family for a in library).items())),
        "per_split": dict(sorted(Counter(a.split for a in library).items())),
        "per_family_split": dict(sorted(by_family_split.items())),
        "watertight": sum(a.watertight for a in library),
        "grid_sdf": sum(a.sdf_kind == "grid" for a in library),
        "mean_volume_m3": float(np.mean([a.volume_m3 for a in library])) if len(library) else 0.0,
        "mean_mass_kg_per_family": {
            family: round(float(np.mean([a.mass_kg for a in library.select(family=family)])), 3)
            for family in sorted({a.family for a in library})
        },
        "seconds": round(time.perf_counter() - start, 3),
    }


def object_input_files(config: ObjectsConfig) -> list[Path]:
    """Real mesh files the library imports (their contents join the artifact key)."""
    files = [Path(m.path) for m in config.real_meshes]
    if config.include_omomo_largebox:
        files.append(omomo_largebox_path())
    return files


OBJECTS_STAGE = StageSpec(
    name="objects",
    schema_version=1,
    config_section="objects",
    upstream=(),
    run=run_objects_stage,
    description="procedural boxes/tables/chairs/platforms + real meshes: meshes, box primitives, SDF, BPS",
    external_inputs=object_input_files,  # type: ignore[arg-type]
)
