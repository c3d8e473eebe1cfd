"""MuJoCo fixes its GL backend at import: any padhoi import path must select headless EGL first."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


@pytest.mark.parametrize("module", ["padhoi.sim.vec_env", "padhoi.rl.stage", "flows.pipeline"])
def test_first_mujoco_import_through_padhoi_selects_egl(module):
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = f"import {module}, mujoco; print(mujoco.GLContext.__module__)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "mujoco.egl"


def test_callers_backend_choice_wins():
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    out = subprocess.run(
        [sys.executable, "-c", "import padhoi, os; print(os.environ['MUJOCO_GL'])"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.stdout.strip() == "osmesa"
