"""The Prefect UI path end to end: a real Prefect server on 127.0.0.1, ``padhoi serve`` registering the
deployments, a run of the ``padhoi-full`` deployment triggered through the API (the objects flow, to stay short),
COMPLETED, every stage a task run of it, the stage table and report artifacts published."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

PADHOI = [sys.executable, "-c", "from flows.cli import main; main()"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = predicate()
        if got:
            return got
        time.sleep(1.0)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_a_deployment_run_triggered_through_the_api_completes_with_every_stage(tmp_path: Path):
    import httpx

    port = _free_port()
    api = f"http://127.0.0.1:{port}/api"
    env = {  # this server's own home and API only, whatever Prefect settings the test session carries
        **{k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")},
        "PREFECT_HOME": str(tmp_path / "prefect"),
        "PREFECT_API_URL": api,
        "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
        "PYTHONUNBUFFERED": "1",
    }
    logs = tmp_path / "logs"
    logs.mkdir()
    server = subprocess.Popen(
        [sys.executable, "-m", "prefect", "server", "start", "--host", "127.0.0.1", "--port", str(port)],
        env=env,
        stdout=open(logs / "server.log", "w"),  # noqa: SIM115 — closed with the process
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    served = None
    try:
        _wait(lambda: _healthy(httpx, api), 180, "the Prefect server")
        served = subprocess.Popen(
            [*PADHOI, "serve", "-c", "smoke", "--set", f"store.root={tmp_path / 'store'}"],
            env=env,
            stdout=open(logs / "serve.log", "w"),  # noqa: SIM115
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        deployment = _wait(lambda: _deployment(httpx, api, "padhoi-full"), 180, "the padhoi-full deployment")
        params = {**deployment["parameters"], "flow_name": "objects"}
        made = httpx.post(
            f"{api}/deployments/{deployment['id']}/create_flow_run", json={"parameters": params}
        )
        assert made.status_code in (200, 201), made.text
        run = made.json()
        state = _wait(lambda: _final_state(httpx, api, run["id"]), 300, "the flow run to finish")
        assert state == "COMPLETED", (logs / "serve.log").read_text()[-3000:]
        tasks = httpx.post(
            f"{api}/task_runs/filter", json={"flow_runs": {"id": {"any_": [run["id"]]}}}
        ).json()
        assert "objects" in {t["name"] for t in tasks}  # the stage is a task of the run (its graph)
        arts = httpx.post(f"{api}/artifacts/filter", json={"flow_runs": {"id": {"any_": [run["id"]]}}}).json()
        assert {"padhoi-stages", "padhoi-run-summary"} <= {a["key"] for a in arts}
    finally:
        if served is not None:
            _stop(served)
        _stop(server)


def _healthy(httpx, api: str) -> bool:
    try:
        return httpx.get(f"{api}/health", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False


def _deployment(httpx, api: str, name: str):
    try:
        found = httpx.post(
            f"{api}/deployments/filter", json={"deployments": {"name": {"any_": [name]}}}, timeout=5
        )
    except httpx.HTTPError:
        return None
    rows = found.json() if found.status_code == 200 else []
    return rows[0] if rows else None


def _final_state(httpx, api: str, run_id: str):
    state = httpx.get(f"{api}/flow_runs/{run_id}", timeout=5).json().get("state") or {}
    return state.get("type") if state.get("type") in ("COMPLETED", "FAILED", "CRASHED", "CANCELLED") else None
