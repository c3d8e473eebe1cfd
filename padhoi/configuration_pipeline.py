"""Pipeline-level config sections: where artifacts live, which task runner, the schedule."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from padhoi.configuration_base import StrictConfig, location_field


class StoreConfig(StrictConfig):
    root: str = location_field(
        ".padhoi/artifacts",
        description="Artifact store root: a local folder or any fsspec URL (s3://bucket/prefix).",
    )
    verify_deep: bool = Field(
        True,
        description="Re-hash every file (sha256) when checking a cached artifact; False checks sizes only.",
    )


class RunnerConfig(StrictConfig):
    kind: Literal["threads", "processes", "dask", "ray"] = Field(
        "threads",
        description="Prefect task runner for fanned-out stage parts. dask/ray need the optional extras.",
    )
    max_workers: int = Field(
        2, ge=1, description="Workers for threads/processes/dask-local runners; CPUs of a local Ray instance."
    )
    address: str | None = Field(
        None,
        description="Existing Dask scheduler (tcp://host:8786) or Ray cluster "
        "(ray://host:10001, host:6379, auto) address (None = start a local one).",
    )


class ScheduleConfig(StrictConfig):
    dataset_cron: str = Field(
        "0 3 * * 0", description="Cron for the scheduled dataset regeneration deployment (UTC)."
    )
    deployment_profile: str | None = Field(
        None,
        description="Profile the scheduled deployment runs; None = the profile `padhoi serve` was given.",
    )

    @field_validator("dataset_cron")
    @classmethod
    def _valid_cron(cls, v: str) -> str:
        problem = cron_problem(v)
        if problem:
            raise ValueError(
                f"dataset_cron={v!r} is not a valid cron ({problem}); fields: min 0-59, hour 0-23, day 1-31, "
                "month 1-12 or jan-dec, weekday 0-7 (0 and 7 = Sunday) or sun-sat; each *, N, N-M, a comma list, with an optional /step"
            )
        return v


# cron field ranges (min, hour, day of month, month, day of week) and the names month / weekday fields accept
_CRON_FIELDS = (("minute", 0, 59), ("hour", 0, 23), ("day", 1, 31), ("month", 1, 12), ("weekday", 0, 7))
_CRON_NAMES = {
    3: {m: i + 1 for i, m in enumerate("jan feb mar apr may jun jul aug sep oct nov dec".split())},
    4: {d: i for i, d in enumerate("sun mon tue wed thu fri sat".split())},
}


def _cron_value(token: str, lo: int, hi: int, names: dict[str, int]) -> int | None:
    """One cron field value (a number in [lo, hi] or a name), None when it is neither."""
    token = token.lower()
    if token in names:
        return names[token]
    return int(token) if token.isdigit() and lo <= int(token) <= hi else None


def cron_problem(expression: str) -> str | None:
    """Why a 5-field cron expression is invalid (None = valid). A strict subset of what the scheduler (Prefect's
    cron parser) accepts: ``*``, ``N``, ``N-M`` and comma lists, each with an optional ``/step``; names for month
    and weekday. Checked at config time so a bad schedule never reaches ``padhoi serve``."""
    fields = expression.split()
    if len(fields) != 5:
        return f"{len(fields)} fields, need 5 space-separated (min hour dom month dow)"
    for index, (text, (name, lo, hi)) in enumerate(zip(fields, _CRON_FIELDS, strict=True)):
        names = _CRON_NAMES.get(index, {})
        for item in text.split(","):
            body, _, step = item.partition("/")
            if step and (not step.isdigit() or not 1 <= int(step) <= hi):
                return f"{name} step {step!r} is not 1-{hi}"
            if body == "*":
                continue
            start, dash, end = body.partition("-")
            first = _cron_value(start, lo, hi, names)
            last = _cron_value(end, lo, hi, names) if dash else first
            if first is None or last is None or last < first:
                return f"{name} {item!r} is not in {lo}-{hi}"
    return None
