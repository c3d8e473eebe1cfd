"""The Ray task runner for real: a partitioned stage fanned out over a local Ray instance.

Same check as ``test_spine_dask.py`` (``spine_fixtures.check_partitioned_stage``): ``experts`` runs
with ``runner.kind = "threads"`` and with ``runner.kind = "ray"`` (a fresh local Ray with 2 CPUs,
as ``flows.runners`` builds it by default; every Prefect task is a Ray task in a Ray worker
*process*, so the stage parts, the cache policy and the result storage must pickle there). Both
runs must publish the same artifacts, and a second Ray run must reuse every stage. Slow (~50 s on
2 loaded cores: Ray starts once per flow run, ~5 s each) and needs the ``ray`` extra, which CI
does not install.
"""

from __future__ import annotations

import pytest
from spine_fixtures import check_partitioned_stage, overrides, submit_spy

from flows.runners import make_task_runner
from padhoi.configuration_pipeline import RunnerConfig
from padhoi.pipeline import load_config


@pytest.fixture()
def ray_submits(monkeypatch):
    """Count the Prefect tasks handed to the Ray task runner, by task name (spy, behaviour unchanged)."""
    prefect_ray = pytest.importorskip("prefect_ray")
    from ray import ObjectRef

    return submit_spy(monkeypatch, prefect_ray.RayTaskRunner, ObjectRef)


@pytest.mark.slow
def test_ray_local_instance_matches_threads_and_caches(prefect_harness, ray_submits, tmp_path):
    import ray

    runner = make_task_runner(load_config("smoke", overrides(tmp_path / "ray", "ray")).runner)
    assert runner.address is None
    assert runner.init_kwargs == {
        "address": "local",
        "num_cpus": 2,
        "include_dashboard": False,
        "namespace": "prefect",
    }
    assert runner.duplicate() == runner  # Prefect duplicates the runner per flow run
    t = check_partitioned_stage("ray", ray_submits, tmp_path)
    assert not ray.is_initialized()  # the runner shut down the Ray instance it started
    print(f"threads {t['threads']:.1f} s | ray (2 CPUs) {t['first']:.1f} s | ray cached {t['cached']:.1f} s")


@pytest.mark.parametrize(
    ("address", "init_kwargs"),
    [
        ("ray://10.0.0.5:10001", {"namespace": "prefect"}),
        ("auto", {"address": "auto", "namespace": "prefect"}),  # ray.init("auto"): connect, never start one
    ],
)
def test_ray_address_connects_to_that_cluster(address, init_kwargs):
    pytest.importorskip("prefect_ray")
    runner = make_task_runner(RunnerConfig(kind="ray", address=address))
    assert runner.address == address and runner.init_kwargs == init_kwargs
    assert runner.duplicate() == runner


@pytest.mark.slow
def test_ray_auto_address_without_a_cluster_is_an_error(monkeypatch):
    """``address = "auto"`` with no Ray running here fails instead of quietly starting a local instance."""
    pytest.importorskip("prefect_ray")
    import ray
    from ray._private.services import find_bootstrap_address, find_gcs_addresses

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    if ray.is_initialized() or find_gcs_addresses() or find_bootstrap_address(None):
        pytest.skip("a Ray instance runs on this machine")
    runner = make_task_runner(RunnerConfig(kind="ray", address="auto"))
    with pytest.raises(ConnectionError, match="Could not find any running Ray instance"), runner:
        pass
    assert not ray.is_initialized()
