"""Through a real Prefect run: all-reused rerun, exact invalidation, corruption recompute, fan-out."""

from __future__ import annotations

from pathlib import Path

from prefect import flow

from flows.pipeline import execute, padhoi_flow
from padhoi.pipeline import load_config


@flow
def _toy_flow(profile: str, targets: list[str]):
    return execute(load_config(profile), targets)


def _statuses(rows):
    return {r["stage"]: r["status"] for r in rows}


def test_reuse_and_invalidation(prefect_harness, toy_stages, toy_profile):
    calls = toy_stages["calls"]
    prof = toy_profile()
    first = _toy_flow(prof, ["b", "p"])
    assert set(_statuses(first).values()) == {"computed"}
    second = _toy_flow(prof, ["b", "p"])
    assert _statuses(second) == {"a": "reused", "b": "reused", "c": "reused", "p": "reused"}
    assert calls == {"a": 1, "b": 1, "c": 1, "parts": 3}
    # change only `a`'s section: a and b recompute, c and p stay reused
    prof2 = toy_profile(cron="5 3 * * 0")
    st3 = _statuses(_toy_flow(prof2, ["b", "p"]))
    assert st3 == {"a": "computed", "b": "computed", "c": "reused", "p": "reused"}
    # corrupt b's artifact: reuse must not hide it
    cfg = load_config(prof2)
    from padhoi.pipeline import Pipeline

    pipe = Pipeline(cfg)
    b_key = [m for m in pipe.store.list("b")][0].key
    path = Path(pipe.store.artifact_path("b", b_key)) / "b.txt"
    path.write_text(path.read_text()[::-1] + "!")
    st4 = _statuses(_toy_flow(prof2, ["b"]))
    assert st4 == {"a": "reused", "b": "computed"}
    assert pipe.store.verify("b", b_key) == []


def _task_run_names(state, expected: set[str] = frozenset(), wait_s: float = 15.0) -> dict[str, str]:
    """Name -> final state name of the Prefect task runs of the flow run that ended in ``state`` (its run graph's
    nodes); task runs reach the API asynchronously (events), so this polls up to ``wait_s`` until ``expected`` are
    all there in a final state."""
    import time

    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId

    deadline = time.monotonic() + wait_s
    while True:
        with get_client(sync_client=True) as client:
            runs = client.read_task_runs(
                flow_run_filter=FlowRunFilter(id=FlowRunFilterId(any_=[state.state_details.flow_run_id]))
            )
        names = {r.name: r.state_name for r in runs if r.state and r.state.is_final()}
        if expected <= names.keys() or time.monotonic() > deadline:
            return names
        time.sleep(0.5)


def test_a_fully_cached_run_shows_every_stage_in_the_run_graph(prefect_harness, toy_stages, toy_profile):
    prof = toy_profile()
    first = _toy_flow(prof, ["b", "p"], return_state=True)
    computed = {"a", "b", "c", "p[0]", "p[1]", "p[2]", "p-finalize"}
    assert computed <= _task_run_names(first, computed).keys()  # computed: the parts fan out
    again = _toy_flow(prof, ["b", "p"], return_state=True)
    rows = again.result()
    assert set(_statuses(rows).values()) == {"reused"}
    names = _task_run_names(again, {"a", "b", "c", "p"})
    assert {"a", "b", "c", "p"} <= names.keys() and not any(
        n.startswith("p[") for n in names
    )  # reused: one task, no parts
    assert {names[n] for n in "abcp"} == {"Cached"}  # the UI shows a reused stage as Cached
    assert toy_stages["calls"]["parts"] == 3
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId

    with get_client(sync_client=True) as client:  # the cached run re-published the stage's report
        arts = client.read_artifacts(
            flow_run_filter=FlowRunFilter(id=FlowRunFilterId(any_=[again.state_details.flow_run_id]))
        )
    assert "c-report" in {a.key for a in arts}
    import time

    from prefect.client.schemas.filters import LogFilter, LogFilterFlowRunId

    deadline, lines = time.monotonic() + 15, []
    while time.monotonic() < deadline and not any(
        "stage a" in m for m in lines
    ):  # logs reach the API in batches
        with get_client(sync_client=True) as client:
            logs = client.read_logs(
                log_filter=LogFilter(flow_run_id=LogFilterFlowRunId(any_=[again.state_details.flow_run_id]))
            )
        lines = [lg.message for lg in logs if lg.level == 20]  # INFO: the UI's Logs tab is not empty
        time.sleep(0.5)
    assert any("stage a" in m for m in lines), lines


def test_named_flow_rejects_unknown(prefect_harness):
    import pytest

    with pytest.raises(ValueError, match="unknown flow"):
        padhoi_flow(flow_name="nope", profile="smoke")


def test_stage_reports_become_prefect_artifacts(prefect_harness, tmp_path):
    import json

    from prefect import flow as _flow

    from flows.reports import _as_rows, publish_stage_reports

    (tmp_path / "results.md").write_text("# table\n| a | b |\n|---|---|\n| 1 | 2 |\n")
    (tmp_path / "losses.json").write_text(
        json.dumps({"step": list(range(1000)), "loss": [1.0 / (i + 1) for i in range(1000)]})
    )
    (tmp_path / "config.json").write_text(json.dumps({"lr": 0.1}))  # not tabular: skipped

    @_flow
    def _f():
        return publish_stage_reports("diffusion", tmp_path)

    keys = _f()
    assert keys == ["diffusion-results", "diffusion-losses"]
    rows = _as_rows(json.loads((tmp_path / "losses.json").read_text()))
    assert len(rows) == 201 and rows[0] == {"step": 0, "loss": 1.0} and rows[-1]["step"] == 999
