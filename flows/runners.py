"""Task-runner choice from config: threads, processes, Dask or Ray (existing engines only)."""

from __future__ import annotations

from typing import Any

from prefect.task_runners import ProcessPoolTaskRunner, ThreadPoolTaskRunner

from padhoi.configuration_pipeline import RunnerConfig


def make_task_runner(cfg: RunnerConfig) -> Any:
    """Build the Prefect task runner named by ``runner.kind``."""
    if cfg.kind == "threads":
        return ThreadPoolTaskRunner(max_workers=cfg.max_workers)
    if cfg.kind == "processes":
        return ProcessPoolTaskRunner(max_workers=cfg.max_workers)
    if cfg.kind == "dask":
        try:
            from prefect_dask import DaskTaskRunner
        except ImportError as exc:
            raise RuntimeError("runner.kind='dask' needs the dask extra: pip install -e '.[dask]'") from exc
        if cfg.address:
            return DaskTaskRunner(address=cfg.address)
        return DaskTaskRunner(cluster_kwargs={"n_workers": cfg.max_workers, "threads_per_worker": 1})
    if cfg.kind == "ray":
        try:
            from prefect_ray import RayTaskRunner
        except ImportError as exc:
            raise RuntimeError("runner.kind='ray' needs the ray extra: pip install -e '.[ray]'") from exc
        return RayTaskRunner(address=cfg.address) if cfg.address else RayTaskRunner()
    raise ValueError(f"runner.kind {cfg.kind!r} is not one of threads, processes, dask, ray")
