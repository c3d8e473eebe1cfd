"""The distributed task runners for real: a partitioned stage fanned out over a local Dask cluster.

``experts`` (source = shipped, two tasks = two parts, one evaluation episode each) runs through
``flows.pipeline.run_flow`` with ``runner.kind = "threads"`` and with ``runner.kind = "dask"``
(a ``LocalCluster`` of 2 worker *processes*, one thread each, as ``flows.runners`` builds it by
default: the stage parts, the Prefect cache policy and the result storage must pickle into other
processes). Both runs must publish the same artifacts, and a second Dask run must be all cache hits.
Ray is not installed here: ``runner.kind = "ray"`` must fail early, naming the extra.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from flows import pipeline as flow_pipeline
from flows.runners import make_task_runner
from padhoi.configuration_pipeline import RunnerConfig
from padhoi.pipeline import load_config
from storage import ArtifactStore

# The smallest real config that still fans out: a 5-object library (no imported mesh, 32 BPS points)
# and the shipped sit/climb experts evaluated on one episode each (climb falls after ~40 frames).
SMALL = [
    "objects.include_omomo_largebox=false", "objects.bps_points=32", "objects.bps_surface_samples=1000",
    "objects.boxes.count=2", "objects.tables.count=0", "objects.chairs.count=2", "objects.platforms.count=1",
    "experts.source=shipped", 'experts.tasks=["sit","climb"]', "experts.eval_episodes=1",
]


def _overrides(root: Path, kind: str) -> list[str]:
    return [f"store.root={root / 'store'}", f"store.state_dir={root / 'state'}", f"runner.kind={kind}",
            "runner.max_workers=2", *SMALL]


def _statuses(rows: list[dict]) -> dict[str, str]:
    return {r["stage"]: r["status"] for r in rows}


def _published(root: Path) -> dict[str, tuple[str, dict[str, str]]]:
    """stage -> (artifact key, {file: sha256}) of everything in the store under ``root``."""
    store = ArtifactStore(root / "store")
    out = {}
    for stage in ("objects", "experts"):
        (man,) = store.list(stage)
        out[stage] = (man.key, {f: e.sha256 for f, e in man.files.items()})
    return out


@pytest.fixture()
def dask_submits(monkeypatch):
    """Count the Prefect tasks handed to the Dask task runner, by task name (spy, behaviour unchanged)."""
    prefect_dask = pytest.importorskip("prefect_dask")
    seen: Counter[str] = Counter()
    original = prefect_dask.DaskTaskRunner.submit

    def submit(self, task, parameters, *args, **kwargs):
        seen[task.name] += 1
        return original(self, task, parameters, *args, **kwargs)

    monkeypatch.setattr(prefect_dask.DaskTaskRunner, "submit", submit)
    monkeypatch.setitem(flow_pipeline.FLOW_TARGETS, "experts", ("experts",))
    return seen


def test_dask_local_cluster_matches_threads_and_caches(prefect_harness, dask_submits, tmp_path):
    t0 = time.perf_counter()
    threads = flow_pipeline.run_flow("experts", "smoke", _overrides(tmp_path / "threads", "threads"))
    t_threads = time.perf_counter() - t0
    assert _statuses(threads) == {"objects": "computed", "experts": "computed"}
    assert not dask_submits

    runner = make_task_runner(load_config("smoke", _overrides(tmp_path / "dask", "dask")).runner)
    assert runner.cluster_kwargs == {"n_workers": 2, "threads_per_worker": 1, "processes": True}
    t0 = time.perf_counter()
    first = flow_pipeline.run_flow("experts", "smoke", _overrides(tmp_path / "dask", "dask"))
    t_dask = time.perf_counter() - t0
    assert _statuses(first) == {"objects": "computed", "experts": "computed"}
    # the unpartitioned stage and both expert parts went to the Dask cluster (the finalise runs in the flow)
    assert dask_submits == {"stage": 1, "stage-part": 2}
    assert _published(tmp_path / "dask") == _published(tmp_path / "threads")
    experts_key = first[1]["key"]
    made = ArtifactStore(tmp_path / "dask" / "store").list("experts")[0].created

    dask_submits.clear()
    t0 = time.perf_counter()
    second = flow_pipeline.run_flow("experts", "smoke", _overrides(tmp_path / "dask", "dask"))
    t_again = time.perf_counter() - t0
    # objects: a Prefect cache hit computed on a Dask worker; experts: the flow's store check, no part submitted
    assert _statuses(second) == {"objects": "cached", "experts": "reused"}
    assert dask_submits == {"stage": 1}
    assert second[1]["key"] == experts_key
    assert ArtifactStore(tmp_path / "dask" / "store").list("experts")[0].created == made
    print(f"threads {t_threads:.1f} s | dask (2 processes) {t_dask:.1f} s | dask cached {t_again:.1f} s")


def test_dask_address_connects_without_starting_a_cluster():
    pytest.importorskip("prefect_dask")
    runner = make_task_runner(RunnerConfig(kind="dask", address="tcp://10.0.0.5:8786"))
    assert runner.address == "tcp://10.0.0.5:8786" and runner.cluster_kwargs == {}
    assert runner.duplicate().address == runner.address  # Prefect duplicates the runner per flow run


@pytest.mark.parametrize(("kind", "module", "extra"), [("ray", "prefect_ray", "ray"), ("dask", "prefect_dask", "dask")])
def test_missing_extra_is_a_clear_error(kind, module, extra, monkeypatch):
    monkeypatch.setitem(sys.modules, module, None)  # as if the extra were not installed
    with pytest.raises(RuntimeError, match=rf"runner.kind='{kind}' needs the '{extra}' extra.*\.\[{extra}\]"):
        make_task_runner(RunnerConfig(kind=kind))


def test_cli_run_with_missing_extra_is_a_short_error(monkeypatch):
    from typer.testing import CliRunner

    from flows.cli import app

    monkeypatch.setitem(sys.modules, "prefect_ray", None)
    res = CliRunner().invoke(app, ["run", "objects", "-c", "smoke", "--set", "runner.kind=ray"])
    text = " ".join(res.output.split())  # rich wraps long lines
    assert res.exit_code == 2 and "pip install -e '.[ray]'" in text and "Traceback" not in text


def test_missing_ray_fails_before_any_work(toy_stages, toy_profile, monkeypatch):
    """`run_flow` builds the task runner before the flow starts: no stage runs."""
    monkeypatch.setitem(sys.modules, "prefect_ray", None)
    with pytest.raises(RuntimeError, match="prefect-ray"):
        flow_pipeline.run_flow("full", toy_profile(), ["runner.kind=ray"])
    assert toy_stages["calls"] == {"a": 0, "b": 0, "c": 0, "parts": 0}


def test_failed_part_discards_staging(prefect_harness, toy_stages, toy_profile, monkeypatch):
    """A part that raises fails the flow run, publishes nothing and leaves no staging folder behind."""
    spec = toy_stages["stages"]["p"]
    good = spec.run_part

    def flaky(ctx, i):
        if i == 1:
            raise RuntimeError("simulated part crash")
        return good(ctx, i)

    monkeypatch.setitem(toy_stages["stages"], "p", type(spec)(**{**spec.__dict__, "run_part": flaky}))
    prof = toy_profile()
    with pytest.raises(RuntimeError, match="simulated part crash"):
        flow_pipeline.run_flow("full", prof, [])
    store = ArtifactStore(Path(prof).parent / "store")
    assert [m.stage for m in store.list("p")] == []
    assert not any((Path(prof).parent / "store" / ".staging").iterdir())
