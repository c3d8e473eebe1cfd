"""The distributed task runners for real: a partitioned stage fanned out over a local Dask cluster.

``experts`` (source = shipped, two tasks = two parts, one evaluation episode each) runs through
``flows.pipeline.run_flow`` with ``runner.kind = "threads"`` and with ``runner.kind = "dask"``
(a ``LocalCluster`` of 2 worker *processes*, one thread each, as ``flows.runners`` builds it by
default: the stage parts, the Prefect cache policy and the result storage must pickle into other
processes). Both runs must publish the same artifacts, and a second Dask run must reuse every stage
(the check itself: ``spine_fixtures.check_partitioned_stage``, shared with ``test_spine_ray.py``).
A missing extra (simulated by hiding its module, so this holds whether or not dask/ray are installed)
must fail early, naming the extra.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from spine_fixtures import check_partitioned_stage, overrides, submit_spy

from flows import pipeline as flow_pipeline
from flows.runners import make_task_runner
from padhoi.configuration_pipeline import RunnerConfig
from padhoi.pipeline import load_config
from storage import ArtifactStore


@pytest.fixture()
def dask_submits(monkeypatch):
    """Count the Prefect tasks handed to the Dask task runner, by task name (spy, behaviour unchanged)."""
    prefect_dask = pytest.importorskip("prefect_dask")
    from distributed import Future

    return submit_spy(monkeypatch, prefect_dask.DaskTaskRunner, Future)


def test_dask_local_cluster_matches_threads_and_caches(prefect_harness, dask_submits, tmp_path):
    runner = make_task_runner(load_config("smoke", overrides(tmp_path / "dask", "dask")).runner)
    assert runner.cluster_kwargs == {
        "n_workers": 2,
        "threads_per_worker": 1,
        "processes": True,
        "data": dict,  # no spill folder named "storage" on the workers' sys.path (flows.runners)
    }
    t = check_partitioned_stage("dask", dask_submits, tmp_path)
    print(
        f"threads {t['threads']:.1f} s | dask (2 processes) {t['first']:.1f} s | dask cached {t['cached']:.1f} s"
    )


def test_dask_address_connects_without_starting_a_cluster():
    pytest.importorskip("prefect_dask")
    runner = make_task_runner(RunnerConfig(kind="dask", address="tcp://10.0.0.5:8786"))
    assert runner.address == "tcp://10.0.0.5:8786" and runner.cluster_kwargs == {}
    assert runner.duplicate().address == runner.address  # Prefect duplicates the runner per flow run


@pytest.mark.parametrize(
    ("kind", "module", "extra"), [("ray", "prefect_ray", "ray"), ("dask", "prefect_dask", "dask")]
)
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
