"""Shared check for the distributed task runners (Dask, Ray): a partitioned stage on a real small config.

``experts`` (source = shipped, two tasks = two parts, one evaluation episode each) runs through
``flows.pipeline.run_flow`` with ``runner.kind = "threads"`` and with the runner under test; both
runs must publish the same artifacts, and a second run must reuse every stage, every task going
through the runner under test (counted by ``submit_spy``).
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

import pytest

from flows import pipeline as flow_pipeline
from storage import ArtifactStore

# The smallest real config that still fans out: a 5-object library (no imported mesh, 32 BPS points)
# and the shipped sit/climb experts evaluated on one episode each (climb falls after ~40 frames).
SMALL = [
    "objects.include_omomo_largebox=false",
    "objects.bps_points=32",
    "objects.bps_surface_samples=1000",
    "objects.boxes.count=2",
    "objects.tables.count=0",
    "objects.chairs.count=2",
    "objects.platforms.count=1",
    "experts.source=shipped",
    'experts.tasks=["sit","climb"]',
    "experts.eval_episodes=1",
]


def overrides(root: Path, kind: str) -> list[str]:
    """``--set`` overrides: a store under ``root``, ``runner.kind = kind`` with 2 workers, ``SMALL``."""
    return [
        f"store.root={root / 'store'}",
        f"runner.kind={kind}",
        "runner.max_workers=2",
        *SMALL,
    ]


def statuses(rows: list[dict]) -> dict[str, str]:
    return {r["stage"]: r["status"] for r in rows}


def published(root: Path) -> dict[str, tuple[str, dict[str, str]]]:
    """stage -> (artifact key, {file: sha256}) of everything in the store under ``root``."""
    store = ArtifactStore(root / "store")
    out = {}
    for stage in ("objects", "experts"):
        (man,) = store.list(stage)
        out[stage] = (man.key, {f: e.sha256 for f, e in man.files.items()})
    return out


def submit_spy(monkeypatch: pytest.MonkeyPatch, runner_cls: type, engine_future: type) -> Counter[str]:
    """Count the Prefect tasks handed to ``runner_cls.submit``, by task name (spy, behaviour unchanged).

    A submission whose Prefect future does not wrap an ``engine_future`` (a Dask or Ray future: the
    task really went to that engine) is counted as ``"<task name>:not-submitted"``. Also narrows
    the ``experts`` flow to the ``experts`` target (objects + experts only).
    """
    seen: Counter[str] = Counter()
    original = runner_cls.submit

    def submit(self, task, parameters, *args, **kwargs):
        future = original(self, task, parameters, *args, **kwargs)
        wrapped = getattr(future, "wrapped_future", None)
        seen[task.name if isinstance(wrapped, engine_future) else f"{task.name}:not-submitted"] += 1
        return future

    monkeypatch.setattr(runner_cls, "submit", submit)
    monkeypatch.setitem(flow_pipeline.FLOW_TARGETS, "experts", ("experts",))
    return seen


def check_partitioned_stage(kind: str, submits: Counter[str], tmp_path: Path) -> dict[str, float]:
    """Run ``experts`` with threads, then twice with ``runner.kind = kind``; assert equal artifacts and a cached rerun.

    Returns the wall times in seconds (``threads``, ``first``, ``cached``).
    """
    t0 = time.perf_counter()
    threads = flow_pipeline.run_flow("experts", "smoke", overrides(tmp_path / "threads", "threads"))
    t_threads = time.perf_counter() - t0
    assert statuses(threads) == {"objects": "computed", "experts": "computed"}
    assert not submits

    t0 = time.perf_counter()
    first = flow_pipeline.run_flow("experts", "smoke", overrides(tmp_path / kind, kind))
    t_first = time.perf_counter() - t0
    assert statuses(first) == {"objects": "computed", "experts": "computed"}
    # the unpartitioned stage and both expert parts went to the runner (the finalise runs in the flow)
    assert submits == {"stage": 1, "stage-part": 2}
    assert published(tmp_path / kind) == published(tmp_path / "threads")
    experts_key = first[1]["key"]
    made = ArtifactStore(tmp_path / kind / "store").list("experts")[0].created

    submits.clear()
    t0 = time.perf_counter()
    second = flow_pipeline.run_flow("experts", "smoke", overrides(tmp_path / kind, kind))
    t_cached = time.perf_counter() - t0
    # both reused from the store as one stage task each (in the run graph), no parts fanned out
    assert statuses(second) == {"objects": "reused", "experts": "reused"}
    assert submits == {"stage": 2}
    assert second[1]["key"] == experts_key
    assert ArtifactStore(tmp_path / kind / "store").list("experts")[0].created == made
    return {"threads": t_threads, "first": t_first, "cached": t_cached}
