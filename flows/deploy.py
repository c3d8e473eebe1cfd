"""Deployments for the Prefect UI: the full pipeline on demand, the dataset regeneration on a cron."""

from __future__ import annotations

from typing import Any

from prefect import serve

from flows.pipeline import dataset_regeneration_flow, padhoi_flow
from padhoi.pipeline import PadhoiConfig


def build_deployments(config: PadhoiConfig, profile: str, overrides: list[str]) -> list[Any]:
    """Runner deployments (``flow.to_deployment``) to hand to ``prefect.serve``."""
    params = {"profile": profile, "overrides": overrides}
    return [
        padhoi_flow.to_deployment(
            name="padhoi-full",
            parameters={"flow_name": "full", **params},
            description="Whole padhoi DAG with per-stage artifact caching.",
        ),
        dataset_regeneration_flow.to_deployment(
            name="dataset-regeneration",
            cron=config.schedule.dataset_cron,
            parameters={"profile": config.schedule.deployment_profile or profile, "overrides": overrides},
            description="Scheduled regeneration of the hybrid dataset (cron from schedule.dataset_cron).",
        ),
    ]


def serve_deployments(deployments: list[Any]) -> None:
    """Block and serve the deployments (needs a Prefect API: ``prefect server start``)."""
    serve(*deployments)
