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
    def _five_fields(cls, v: str) -> str:
        if len(v.split()) != 5:
            raise ValueError(
                f"dataset_cron must have 5 space-separated fields (min hour dom month dow), got {v!r}"
            )
        # the deployment's scheduler is Prefect's: check with its own cron parser now, not when `padhoi serve` starts
        from prefect.client.schemas.schedules import CronSchedule

        try:
            CronSchedule(cron=v)
        except ValueError as exc:
            raise ValueError(
                f"dataset_cron={v!r} is not a valid cron (min 0-59, hour 0-23, day 1-31, month 1-12, weekday 0-6)"
            ) from exc
        return v
