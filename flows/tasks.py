"""Prefect tasks wrapping padhoi stages.

The artifact store is the only cache: a stage task plans its artifact key (config sections + upstream keys + code
version of the stage's modules, see ``padhoi.pipeline``) and reuses the verified artifact with that key, or
computes and publishes it. Prefect persists no task results: its result files are deserialised with whatever
serializer the file itself names (pickle included), so a swapped file in the state folder would run code. A reused
stage ends in a Prefect state named ``Cached`` so the UI shows it as one.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from prefect import task
from prefect.cache_policies import NO_CACHE
from prefect.states import Completed, State

from padhoi.pipeline import PadhoiConfig, Pipeline, StageAttempt, StageRun
from storage import ArtifactRef


def pipeline_from(config_json: dict[str, Any]) -> Pipeline:
    """Rebuild the pipeline inside a task (tasks may run in other processes)."""
    return Pipeline(PadhoiConfig.model_validate(config_json))


def resolve_refs(upstream: dict[str, Any]) -> dict[str, ArtifactRef]:
    return {
        k: v if isinstance(v, ArtifactRef) else ArtifactRef.model_validate(v) for k, v in upstream.items()
    }


def _stage_state(run: StageRun) -> State:
    """The task's final state: its data is ``{"ref", "status"}``; a reused artifact shows as ``Cached``."""
    data = {"ref": run.ref, "status": run.status}
    message = f"{run.status} {run.ref.stage}/{run.ref.key[:12]}"
    if run.status == "reused":
        return Completed(data=data, name="Cached", message=message)
    return Completed(data=data, message=message)


class _ProgressSink:
    """Throttled bridge from a stage's progress callback to a Prefect progress artifact."""

    def __init__(self, stage: str) -> None:
        self.stage = stage
        self.artifact_id = None
        self.last = 0.0

    def __call__(self, fraction: float, message: str = "") -> None:
        now = time.monotonic()
        if now - self.last < 1.0 and fraction < 1.0:
            return
        self.last = now
        from prefect.artifacts import create_progress_artifact, update_progress_artifact

        pct = max(0.0, min(100.0, 100.0 * fraction))
        try:
            if self.artifact_id is None:
                self.artifact_id = create_progress_artifact(
                    progress=pct,
                    key=f"progress-{self.stage.replace('_', '-')}",
                    description=f"{self.stage}: {message}",
                )
            else:
                update_progress_artifact(
                    self.artifact_id, progress=pct, description=f"{self.stage}: {message}"
                )
        except Exception:  # progress is best-effort; never fail a stage over it
            pass


_NO_RESULTS = {"cache_policy": NO_CACHE, "persist_result": False}


@task(name="stage", task_run_name="{stage}", **_NO_RESULTS)
def stage_task(stage: str, config_json: dict[str, Any], upstream: dict[str, ArtifactRef]) -> State:
    """Run (or reuse) one unpartitioned stage; the state's data is ``{"ref": ArtifactRef, "status": str}``."""
    pipe = pipeline_from(config_json)
    return _stage_state(pipe.run_stage(stage, resolve_refs(upstream), progress=_ProgressSink(stage)))


@task(name="stage-part", task_run_name="{stage}[{index}]", **_NO_RESULTS)
def stage_part_task(
    stage: str,
    config_json: dict[str, Any],
    upstream: dict[str, ArtifactRef],
    staging: str,
    started: float,
    index: int,
) -> dict[str, Any]:
    """``Pipeline.run_part``: part ``index`` of a partitioned stage into the shared staging folder."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    pipe = pipeline_from(config_json)
    plan = pipe.plan(stage, resolve_refs(upstream))
    return pipe.run_part(StageAttempt(plan, Path(staging), started, 0), index)


@task(name="stage-finalize", task_run_name="{stage}-finalize", **_NO_RESULTS)
def stage_finalize_task(
    stage: str,
    config_json: dict[str, Any],
    upstream: dict[str, ArtifactRef],
    staging: str,
    part_figures: list[dict[str, Any]],
    started: float,
) -> State:
    """``Pipeline.finish``: a partitioned stage's run over its parts, published atomically."""
    pipe = pipeline_from(config_json)
    plan = pipe.plan(stage, resolve_refs(upstream))
    attempt = StageAttempt(plan, Path(staging), started, len(part_figures))
    return _stage_state(pipe.finish(attempt, part_figures, progress=_ProgressSink(stage)))
