"""The padhoi Prefect flows: the whole DAG, or a named sub-graph, with per-stage caching.

Each stage becomes a task (``flows.tasks.stage_task``) that reuses the verified artifact of its key from the store
(shown as ``Cached`` in the UI) or computes and publishes it; partitioned
stages (``StageSpec.num_parts``) that must be computed fan their parts out over the configured task runner, one
writer per part, then finalise and publish, through the same ``Pipeline.begin / run_part / finish`` the in-process
runner uses. Reused stages, partitioned ones included, are tasks too, so the run graph shows every stage.
The run ends with a Prefect table artifact of the stages.
"""

from __future__ import annotations

import datetime as _dt
import time
from typing import Any

from prefect import flow, get_run_logger
from prefect.artifacts import create_markdown_artifact, create_table_artifact
from prefect.futures import wait

from flows.reports import publish_stage_reports
from flows.runners import make_task_runner, worker_api
from flows.shutdown import guard_ephemeral_server
from flows.tasks import stage_finalize_task, stage_part_task, stage_task
from padhoi.pipeline import PadhoiConfig, Pipeline, load_config, stage_order
from storage import ArtifactRef

# Named flows -> target stages (None = everything registered).
FLOW_TARGETS: dict[str, tuple[str, ...] | None] = {
    "full": None,
    "objects": ("objects",),
    "dataset": ("shards",),
    "diffusion": ("diffusion",),
    "evaluate": ("evaluate",),
    "retarget-eval": ("retarget_eval",),
    "rollouts": ("rollouts",),
    "paper": (
        "evaluate",
        "retarget_eval",
    ),  # once per experiment of the profile's [paper] section, then the report
}


def _figure_summary(figures: dict[str, Any], limit: int = 4) -> str:
    items = [(k, v) for k, v in figures.items() if isinstance(v, (int, float, str, bool))][:limit]
    return ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in items)


def _fan_out(
    pipe: Pipeline, plan: Any, cfg_json: dict[str, Any], ups: dict[str, ArtifactRef], logger: Any
) -> dict[str, Any]:
    """Compute a partitioned stage: ``Pipeline.begin``, one Prefect task per part, then the finalise task."""
    name = plan.spec.name
    attempt = pipe.begin(plan)
    logger.info("stage %s: fanning out %d parts", name, attempt.parts)
    part_futs = [
        stage_part_task.submit(name, cfg_json, ups, str(attempt.staging), attempt.started, i)
        for i in range(attempt.parts)
    ]
    try:
        figs = [f.result() for f in part_futs]
    except BaseException:  # a part failed: let the others stop writing, drop the staging
        wait(part_futs)
        pipe.abort(attempt)
        raise
    final = stage_finalize_task(  # in the flow's process: the staging folder is local to it
        name, cfg_json, ups, str(attempt.staging), figs, attempt.started, return_state=True
    )
    return final.result()


def execute(config: PadhoiConfig, targets: list[str] | None) -> list[dict[str, Any]]:
    """Body of every padhoi flow (must run inside a Prefect flow)."""
    logger = get_run_logger()
    guard_ephemeral_server()  # a SIGKILL of this process must not leave Prefect's temporary server listening
    pipe = Pipeline(config)
    cfg_json = config.model_dump(mode="json")
    started_utc = _dt.datetime.now(_dt.UTC)
    run_name = f"{config.profile}-{started_utc.strftime('%Y%m%dT%H%M%S%f')}"
    refs: dict[str, ArtifactRef] = {}
    states: dict[str, str] = {}
    rows: list[dict[str, Any]] = []
    with pipe.lease(run_name):  # in progress until the run record pins what it made
        for name in stage_order(pipe.stages, targets):
            spec = pipe.stages[name]
            ups = {u: refs[u] for u in spec.upstream}
            t0 = time.perf_counter()
            plan = pipe.plan(name, ups)
            pipe.register(plan)  # gc keeps what this run is about to reuse or make
            partitioned = spec.num_parts is not None and spec.run_part is not None
            outcome = None
            if partitioned and not pipe.is_cached(plan):  # fan the parts out over the task runner
                with pipe.store.key_lock(name, plan.key):  # another run computing this key: wait, then reuse
                    if not pipe.is_cached(plan):
                        outcome = _fan_out(pipe, plan, cfg_json, ups, logger)
            if outcome is None:  # computed or reused: every stage is a Prefect task in the run graph
                outcome = stage_task.submit(name, cfg_json, ups).result()
            ref, status = outcome["ref"], outcome["status"]
            refs[name] = ref
            man = pipe.store.manifest(name, ref.key)
            states[name] = status
            rows.append(
                {
                    "stage": name,
                    "ref": f"{name}:{ref.key}",
                    "key": ref.key[:12],
                    "status": status,
                    "duration_s": round(time.perf_counter() - t0, 2)
                    if status != "computed"
                    else man.duration_s,
                    "figures": _figure_summary(man.figures),
                }
            )
            logger.info("stage %-12s %-8s %s %s", name, status, ref.key[:12], rows[-1]["figures"])
            try:  # every run shows its stages' reports, reused and cached ones too
                publish_stage_reports(name, pipe.store.open_local(ref, verify=False))
            except Exception as exc:  # UI niceties never fail a run
                logger.warning("stage %s: could not publish reports: %s", name, exc)
        pipe.store.record_run(run_name, refs, {"profile": config.profile, "statuses": states})
    try:
        create_table_artifact(
            table=rows, key="padhoi-stages", description=f"padhoi stages ({config.profile})"
        )
        md = "\n".join(
            f"- **{r['stage']}** `{r['key']}` {r['status']} ({r['duration_s']} s) {r['figures']}"
            for r in rows
        )
        create_markdown_artifact(
            markdown=f"# padhoi run ({config.profile})\n\n{md}\n", key="padhoi-run-summary"
        )
    except Exception as exc:  # artifacts are a UI nicety; the run itself succeeded
        logger.warning("could not create Prefect artifacts: %s", exc)
    return rows


def paper_experiments(profile: str, overrides: list[str]) -> list[dict[str, Any]]:
    """Body of the ``paper`` flow: every experiment of the profile's ``[paper]`` section through evaluate (and
    retarget_eval once), stages it does not change reused; then ``paper_report.md`` / ``.json`` beside the store
    (``<store root>/../reports/paper_<profile>/``) and as a Prefect markdown artifact."""
    import json
    from pathlib import Path

    from padhoi.paper_report import report, write_report

    base = load_config(profile, overrides)
    rows: list[dict[str, Any]] = []
    evaluations: dict[str, dict[str, Any]] = {}
    quality = None
    for name, extra in base.paper.experiments.items():
        cfg = load_config(profile, [*overrides, *extra])
        targets = ["evaluate", "retarget_eval"] if quality is None else ["evaluate"]
        got = execute(cfg, targets)
        rows += [{**r, "stage": f"{name}/{r['stage']}"} for r in got if r["stage"] in targets]
        store = Pipeline(cfg).store
        refs = {r["ref"].split(":", 1)[0]: r["ref"] for r in got}
        folder = store.open_local(store.resolve(refs["evaluate"], "evaluate"))
        evaluations[name] = {
            "results": json.loads((folder / "results.json").read_text()),
            "per_window": json.loads((folder / "per_window.json").read_text()),
        }
        if quality is None:
            rq = store.open_local(store.resolve(refs["retarget_eval"], "retarget_eval"))
            quality = json.loads((rq / "retarget_quality.json").read_text())
    sizes = {
        n: {g: e["results"].get(g, {}).get("windows", 0) for g in ("seen", "unseen", "unseen_sim")}
        for n, e in evaluations.items()
    }
    setup = {
        "profile": profile,
        "overrides": " ".join(overrides) or "none",
        "windows per experiment (seen / unseen / unseen_sim)": json.dumps(sizes),
        "evaluate seed": base.evaluate.seed,
        "bootstrap": f"{base.paper.bootstrap} resamples, seed {base.paper.seed}",
    }
    markdown, data = report(evaluations, quality, setup, base.paper)
    out = Path(base.store.root).parent / "reports" / f"paper_{profile}"
    write_report(out, markdown, data)
    try:
        create_markdown_artifact(markdown=markdown, key=f"paper-report-{profile}".replace("_", "-"))
    except Exception as exc:  # a UI nicety; the report is on disk
        get_run_logger().warning("could not publish the paper report artifact: %s", exc)
    rows.append(
        {
            "stage": "paper_report",
            "ref": "",
            "key": "-",
            "status": "computed",
            "duration_s": 0.0,
            "figures": f"report={out / 'paper_report.md'}",
        }
    )
    return rows


@flow(name="padhoi", log_prints=True, persist_result=False)
def padhoi_flow(
    flow_name: str = "full", profile: str = "smoke", overrides: list[str] | None = None
) -> list[dict[str, Any]]:
    """Run a named padhoi flow (``full``, ``objects``, ``dataset``, …) on a profile."""
    if flow_name not in FLOW_TARGETS:
        raise ValueError(f"unknown flow {flow_name!r}; known: {sorted(FLOW_TARGETS)}")
    if flow_name == "paper":
        return paper_experiments(profile, overrides or [])
    config = load_config(profile, overrides or [])
    targets = FLOW_TARGETS[flow_name]
    return execute(config, list(targets) if targets else None)


@flow(name="padhoi-dataset-regeneration", log_prints=True, persist_result=False)
def dataset_regeneration_flow(
    profile: str = "default", overrides: list[str] | None = None
) -> list[dict[str, Any]]:
    """Scheduled regeneration of the hybrid dataset (objects → … → shards)."""
    config = load_config(profile, overrides or [])
    return execute(config, list(FLOW_TARGETS["dataset"] or ()))


def run_flow(flow_name: str, profile: str, overrides: list[str]) -> list[dict[str, Any]]:
    """Validate the config (before any work), then run the flow on the task runner it names."""
    config = load_config(profile, overrides)
    runner = make_task_runner(config.runner)
    with worker_api(config.runner):  # local worker processes share this process's Prefect API
        return padhoi_flow.with_options(task_runner=runner)(
            flow_name=flow_name, profile=profile, overrides=overrides
        )
