"""The Ray task runner for real: a partitioned stage fanned out over a local Ray instance.

Same check as ``test_spine_dask.py`` (``spine_fixtures.check_partitioned_stage``): ``experts`` runs
with ``runner.kind = "threads"`` and with ``runner.kind = "ray"`` (a fresh local Ray with 2 CPUs,
as ``flows.runners`` builds it by default; every Prefect task is a Ray task in a Ray worker
*process*, so the stage parts, the cache policy and the result storage must pickle there). Both
runs must publish the same artifacts, and a second Ray run must reuse every stage. In the default
suite (the ``test`` extra installs ray and prefect-ray): ~40 s on one shared core, nearly all of it
Ray starting per flow run (~6 s, ~1.5 s to stop) and each fresh Ray worker importing Prefect and
padhoi's stages (~5 s) before its first task. Also: the workers share the flow's temporary Prefect
API instead of each starting one (``flows.runners.worker_api``).
"""

from __future__ import annotations

import prefect.server.api.server
import prefect_ray
import pytest
import ray
from prefect.context import serialize_context
from prefect.settings import PREFECT_API_URL, PREFECT_SERVER_EPHEMERAL_ENABLED, temporary_settings
from ray._private.services import find_bootstrap_address, find_gcs_addresses
from spine_fixtures import check_partitioned_stage, overrides, submit_spy

from flows.runners import make_task_runner, worker_api
from padhoi.configuration_pipeline import RunnerConfig
from padhoi.pipeline import load_config


@pytest.fixture()
def ray_submits(monkeypatch):
    """Count the Prefect tasks handed to the Ray task runner, by task name (spy, behaviour unchanged)."""
    return submit_spy(monkeypatch, prefect_ray.RayTaskRunner, ray.ObjectRef)


def test_ray_local_instance_matches_threads_and_caches(prefect_harness, ray_submits, tmp_path):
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
    runner = make_task_runner(RunnerConfig(kind="ray", address=address))
    assert runner.address == address and runner.init_kwargs == init_kwargs
    assert runner.duplicate() == runner


def test_ray_auto_address_without_a_cluster_is_an_error(monkeypatch):
    """``address = "auto"`` with no Ray running here fails instead of quietly starting a local instance."""
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    if ray.is_initialized() or find_gcs_addresses() or find_bootstrap_address(None):
        pytest.skip("a Ray instance runs on this machine")
    runner = make_task_runner(RunnerConfig(kind="ray", address="auto"))
    with pytest.raises(ConnectionError, match="Could not find any running Ray instance"), runner:
        pass
    assert not ray.is_initialized()


class _FakeServer:
    """Stands in for Prefect's temporary server (``SubprocessASGIServer``): records its starts, starts nothing."""

    api_url = "http://127.0.0.1:8999/api"
    starts = 0

    def start(self) -> None:
        type(self).starts += 1


@pytest.mark.parametrize(
    ("cfg", "shared"),
    [
        (RunnerConfig(kind="ray"), True),
        (RunnerConfig(kind="dask"), True),
        (RunnerConfig(kind="processes"), True),
        (RunnerConfig(kind="threads"), False),  # the tasks run in the flow's process
        (RunnerConfig(kind="ray", address="auto"), False),  # a cluster's workers cannot reach 127.0.0.1
    ],
)
def test_local_workers_share_the_flows_temporary_api(cfg, shared, monkeypatch):
    """With no API configured (``padhoi run``), the flow's temporary server URL travels with every task."""
    monkeypatch.setattr(prefect.server.api.server, "SubprocessASGIServer", _FakeServer)
    monkeypatch.setattr(_FakeServer, "starts", 0)
    no_api = {"updates": {PREFECT_SERVER_EPHEMERAL_ENABLED: True}, "restore_defaults": {PREFECT_API_URL}}
    with temporary_settings(**no_api), worker_api(cfg) as url:
        carried = serialize_context()["settings_context"]["settings"]["api"]["url"]
    expected = _FakeServer.api_url if shared else None
    assert (url, carried, _FakeServer.starts) == (expected, expected, int(shared))
    # a configured API (a Prefect server, the test harness) is kept as it is
    with temporary_settings(updates={PREFECT_API_URL: "http://prefect:4200/api"}), worker_api(cfg) as url:
        assert url is None and PREFECT_API_URL.value() == "http://prefect:4200/api"
    assert _FakeServer.starts == int(shared)
