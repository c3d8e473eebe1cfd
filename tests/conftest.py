"""Shared fixtures: one Prefect test harness per session, isolated stores, a shared cache folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")
os.environ.setdefault("PREFECT_LOGGING_LEVEL", "INFO")  # as the CLI: INFO to the API, the console quiet
os.environ.setdefault("PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL", "WARNING")
os.environ.setdefault("MUJOCO_GL", "egl")
# Caches that are expensive to build (anny rig, warp kernels) are shared by the whole suite and CI.
_CACHE = Path(os.environ.setdefault("PADHOI_CACHE_DIR", str(Path.home() / ".cache" / "padhoi")))
os.environ.setdefault("ANNY_CACHE_DIR", str(_CACHE / "anny"))
os.environ.setdefault("WARP_CACHE_PATH", str(_CACHE / "warp"))


@pytest.fixture(scope="session")
def prefect_harness():
    """A temporary Prefect API for the whole test session (starting one costs ~10 s)."""
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=180):
        yield


@pytest.fixture(scope="session")
def omomo_largebox():
    """The OMOMO large box (from the installed holosoma_retargeting) as a simulator object, small BPS/SDF grids."""
    pytest.importorskip("holosoma_retargeting")
    from padhoi.objects.bps import make_bps_basis
    from padhoi.objects.library import asset_from_mesh, omomo_largebox_path
    from padhoi.sim.scene import SceneObject

    asset = asset_from_mesh(
        omomo_largebox_path(),
        make_bps_basis(64, 1.0, 0),
        object_id="omomo_largebox",
        family="box",
        split="seen",
        density_kg_m3=100.0,
        friction=0.9,
        grid_resolution=16,
        bps_samples=500,
    )
    return SceneObject.from_asset(asset)
