"""Prefect tasks wrapping padhoi stages, and the cache policy that makes Prefect agree with the store.

``ArtifactCachePolicy`` returns the stage's artifact key (config sections + upstream keys + code
version of the stage's modules, see ``padhoi.pipeline``) *only if that artifact is published and
verifies*; otherwise it returns ``None`` so the task runs. Prefect's ``TASK_SOURCE`` would hash
only the task body; our key covers the stage's whole code, so an edited helper recomputes.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from prefect import task
from prefect.cache_policies import CachePolicy
from prefect.context import TaskRunContext

from padhoi.pipeline import PadhoiConfig, Pipeline, StageAttempt
from storage import ArtifactRef, ArtifactStore


def pipeline_from(config_json: dict[str, Any]) -> Pipeline:
    """Rebuild the pipeline inside a task (tasks may run in other processes)."""
    return Pipeline(PadhoiConfig.model_validate(config_json))


def resolve_refs(upstream: dict[str, Any]) -> dict[str, ArtifactRef]:
    return {
        k: v if isinstance(v, ArtifactRef) else ArtifactRef.model_validate(v) for k, v in upstream.items()
    }


@dataclass
class ArtifactCachePolicy(CachePolicy):
    """Cache key = artifact key. While the artifact is missing or fails verification, any Prefect
    record under that key is dropped first, so Prefect runs the task instead of replaying a ref to
    a broken artifact; the run then records the key afresh (next run: a Prefect cache hit)."""

    result_dir: Path | None = None

    def compute_key(
        self, task_ctx: TaskRunContext, inputs: dict[str, Any], flow_parameters: dict[str, Any], **kwargs: Any
    ) -> str | None:
        try:
            pipe = pipeline_from(inputs["config_json"])
            plan = pipe.plan(inputs["stage"], resolve_refs(inputs["upstream"]))
        except Exception:  # unresolvable inputs: never cache on doubt
            return None
        key = f"padhoi-{plan.spec.name}-{plan.key}"
        if not pipe.is_cached(plan):
            for folder in (self.key_storage, self.result_dir):
                if isinstance(folder, (str, Path)):
                    (Path(folder) / key).unlink(missing_ok=True)
        return key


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


@task(name="stage", cache_policy=ArtifactCachePolicy(), persist_result=True, task_run_name="{stage}")
def stage_task(stage: str, config_json: dict[str, Any], upstream: dict[str, ArtifactRef]) -> ArtifactRef:
    """Run (or reuse) one unpartitioned stage; returns its ArtifactRef."""
    pipe = pipeline_from(config_json)
    run = pipe.run_stage(stage, resolve_refs(upstream), progress=_ProgressSink(stage))
    return run.ref


@task(name="stage-part", task_run_name="{stage}[{index}]")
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


@task(name="stage-finalize", task_run_name="{stage}-finalize")
def stage_finalize_task(
    stage: str,
    config_json: dict[str, Any],
    upstream: dict[str, ArtifactRef],
    staging: str,
    part_figures: list[dict[str, Any]],
    started: float,
) -> ArtifactRef:
    """``Pipeline.finish``: a partitioned stage's run over its parts, published atomically."""
    pipe = pipeline_from(config_json)
    plan = pipe.plan(stage, resolve_refs(upstream))
    attempt = StageAttempt(plan, Path(staging), started, len(part_figures))
    return pipe.finish(attempt, part_figures, progress=_ProgressSink(stage)).ref


def configure_task_storage(state_dir: str | Path) -> dict[str, Any]:
    """Options giving Prefect a result store and a *separate* cache-key store under ``state_dir``."""
    state = Path(state_dir).resolve()
    results, keys = state / "prefect-results", state / "prefect-cache-keys"
    results.mkdir(parents=True, exist_ok=True)
    keys.mkdir(parents=True, exist_ok=True)
    import hashlib

    from prefect.filesystems import LocalFileSystem

    block = LocalFileSystem(basepath=str(results))
    name = "padhoi-results-" + hashlib.sha256(str(results).encode()).hexdigest()[:10]
    block.save(name, overwrite=True)  # Prefect needs result storage persisted server-side
    return {
        "result_storage": block,
        "cache_policy": ArtifactCachePolicy(key_storage=keys, result_dir=results),
    }


def store_for(config: PadhoiConfig) -> ArtifactStore:
    return ArtifactStore(config.store.root)
