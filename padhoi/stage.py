"""The stage contract: every box of the pipeline is a pure function of (config section, upstream artifacts).

A stage never imports Prefect and never touches the artifact store directly. The runner
(`padhoi.pipeline`) resolves the artifact key, hands the stage local folders of its upstream
artifacts (read-only) and an empty output folder, and publishes what the stage wrote.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel


def _no_progress(fraction: float, message: str = "") -> None:
    """Default progress sink (fraction in [0, 1])."""


@dataclass
class StageContext:
    """What a stage function receives."""

    config: BaseModel  # this stage's resolved config section
    inputs: dict[str, Path]  # upstream stage name -> local artifact folder (read-only)
    out_dir: Path  # empty folder; everything written here becomes the artifact
    upstream_keys: dict[str, str] = field(default_factory=dict)  # upstream stage name -> artifact key
    shared: dict[str, BaseModel] = field(default_factory=dict)  # declared shared sections, e.g. "body", "sim"
    part_figures: list[dict[str, Any]] = field(default_factory=list)  # partitioned stages: what each part returned
    progress: Callable[[float, str], None] = _no_progress


StageFn = Callable[[StageContext], dict[str, Any]]
PartCountFn = Callable[[StageContext], int]
PartFn = Callable[[StageContext, int], dict[str, Any]]
ExternalInputsFn = Callable[[BaseModel], list[Path]]


@dataclass(frozen=True)
class StageSpec:
    """Static description of a stage.

    ``code_modules`` are dotted module or package names whose source files form the stage's code
    version (a package covers every ``.py`` below it), so editing a helper invalidates the cache.
    A stage may be *partitioned* (see ``num_parts``/``run_part``) so the flow can fan it out.
    ``shared_sections`` names root-config sections other than its own that the stage reads (e.g.
    the ``body`` model choice or the ``sim`` physics settings); they are part of the key and arrive
    in ``StageContext.shared``. ``run`` returns JSON-serialisable figures (counts, quality) that go
    into the manifest.
    """

    name: str
    schema_version: int
    config_section: str
    upstream: tuple[str, ...]
    code_modules: tuple[str, ...]
    run: StageFn
    description: str = ""
    shared_sections: tuple[str, ...] = ()  # other root-config sections this stage reads (hashed into its key)
    # Partitioned stages (fan-out): ``num_parts(ctx)`` independent parts, each written by exactly one
    # ``run_part(ctx, i)`` call into its own files under ``ctx.out_dir`` (one writer per shard); the
    # flow runs parts on its task runner (processes, Dask, Ray), then ``run(ctx)`` finalises with
    # ``ctx.part_figures`` filled in part order.
    num_parts: PartCountFn | None = None
    run_part: PartFn | None = None
    # Files the stage reads from outside the store (user meshes, mocap files, installed package data):
    # their content fingerprints join the key, so replacing a file recomputes the stage.
    external_inputs: ExternalInputsFn | None = None
