"""Task-runner choice from config: threads, processes, Dask or Ray (existing engines only).

Dask: without ``runner.address`` a ``distributed.LocalCluster`` of ``max_workers`` worker
*processes* (one thread each) starts per flow run; with an address the flow connects to that
scheduler. Stage parts write into the store's staging folder (``ArtifactStore.staging_dir``: inside
a local root, else a temp folder of the flow's machine), so remote workers must see the same local
``store.root`` path (a shared file system).

Ray: without ``runner.address`` a fresh local Ray instance with ``max_workers`` CPUs starts per flow
run (``ray.init(address="local")``: never attaches to a Ray cluster that happens to run on the
machine or is named by ``RAY_ADDRESS``; no dashboard); each Prefect task is one Ray task (1 CPU),
run by Ray worker *processes*. With an address (``"<head>:6379"``, ``"ray://<head>:10001"``, or
``"auto"``: the cluster ``ray start`` runs on this machine, an error if none) the flow connects to
that cluster; its workers need padhoi installed and the same local store paths, as with Dask.
Workers inherit the environment the driver had when Ray started; the Prefect API URL and settings
travel with each task (Prefect's serialized context).

Prefect API: a process that finds no ``PREFECT_API_URL`` starts its own temporary Prefect server
(``prefect.client.orchestration.get_client``), so with no API configured every local worker process
(processes, or Dask/Ray without an address) would start one. ``worker_api`` starts the flow's
temporary server first and puts its URL into the settings the tasks carry. Workers on other machines
(``runner.address``) cannot reach that 127.0.0.1 server: set ``PREFECT_API_URL`` to a server they can.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from prefect.task_runners import ProcessPoolTaskRunner, ThreadPoolTaskRunner

from padhoi.configuration_pipeline import RunnerConfig

# runner.kind -> (extra in pyproject.toml, the package it installs)
EXTRAS = {"dask": ("dask", "prefect-dask>=0.3"), "ray": ("ray", "prefect-ray>=0.6")}


class MissingExtraError(RuntimeError):
    """``runner.kind`` names a task runner whose optional extra is not installed (the message says how to install it)."""


def _missing_extra(kind: str, exc: ImportError) -> MissingExtraError:
    extra, package = EXTRAS[kind]
    return MissingExtraError(
        f"runner.kind='{kind}' needs the '{extra}' extra ({package}): "
        f"pip install -e '.[{extra}]' (or pip install '{package}'); import failed: {exc}"
    )


def ray_local_init_kwargs(num_cpus: int) -> dict[str, Any]:
    """``ray.init`` keyword arguments for a fresh local Ray instance of ``num_cpus`` CPUs (no dashboard)."""
    return {"address": "local", "num_cpus": num_cpus, "include_dashboard": False}


def local_workers(cfg: RunnerConfig) -> bool:
    """Whether the runner runs its tasks in worker processes it starts on this machine."""
    return cfg.kind == "processes" or (cfg.kind in ("dask", "ray") and not cfg.address)


@contextmanager
def worker_api(cfg: RunnerConfig) -> Iterator[str | None]:
    """Run the flow with a Prefect API URL its local workers share; yields the URL it set (None: left unchanged).

    Only when the runner starts local workers, no ``PREFECT_API_URL`` is set and Prefect may start a temporary
    server: this process starts it (``flows.shutdown`` guards it as any other) instead of one per worker.
    """
    from prefect.settings import PREFECT_API_URL, PREFECT_SERVER_EPHEMERAL_ENABLED, temporary_settings

    if not local_workers(cfg) or PREFECT_API_URL.value() or not PREFECT_SERVER_EPHEMERAL_ENABLED.value():
        yield None
        return
    from prefect.server.api.server import SubprocessASGIServer

    server = SubprocessASGIServer()  # Prefect's own temporary server, as get_client would start it
    server.start()
    with temporary_settings(updates={PREFECT_API_URL: server.api_url}):
        yield server.api_url


def make_task_runner(cfg: RunnerConfig) -> Any:
    """Build the Prefect task runner named by ``runner.kind`` (raises ``MissingExtraError`` when its extra is missing)."""
    if cfg.kind == "threads":
        return ThreadPoolTaskRunner(max_workers=cfg.max_workers)
    if cfg.kind == "processes":
        return ProcessPoolTaskRunner(max_workers=cfg.max_workers)
    if cfg.kind == "dask":
        try:
            from prefect_dask import DaskTaskRunner
        except ImportError as exc:
            raise _missing_extra("dask", exc) from exc
        if cfg.address:
            return DaskTaskRunner(address=cfg.address)
        return DaskTaskRunner(
            cluster_kwargs={
                "n_workers": cfg.max_workers,
                "threads_per_worker": 1,
                "processes": True,
                # worker memory: a plain dict, no spill-to-disk folder. Dask names that folder "storage" inside the
                # worker's scratch folder, which it puts on sys.path: with an editable install (an import hook, not
                # a path entry) `import storage` in a worker then found the empty folder, tasks failed to unpickle
                # and the flow waited forever. Stage results are artifact references: nothing here needs spilling.
                "data": dict,
            }
        )
    if cfg.kind == "ray":
        try:
            from prefect_ray import RayTaskRunner
        except ImportError as exc:
            raise _missing_extra("ray", exc) from exc
        if cfg.address == "auto":  # prefect-ray alone would start a local instance when no cluster runs
            return RayTaskRunner(address="auto", init_kwargs={"address": "auto"})
        if cfg.address:
            return RayTaskRunner(address=cfg.address)
        return RayTaskRunner(init_kwargs=ray_local_init_kwargs(cfg.max_workers))
    raise ValueError(f"runner.kind {cfg.kind!r} is not one of threads, processes, dask, ray")
