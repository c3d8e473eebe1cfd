"""anny's Warp start-up is silent on a CPU machine unless PADHOI_VERBOSE=1 (no banner, no CUDA-driver line)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

CODE = "from padhoi.body.anny_backend import quiet_warp; quiet_warp(); import anny.skinning.warp_skinning"


@pytest.mark.parametrize("verbose", [False, True])
def test_warp_banner_only_when_verbose(verbose):
    pytest.importorskip("warp")
    env = {k: v for k, v in os.environ.items() if k not in ("PADHOI_VERBOSE", "PADHOI_DEBUG")}
    if verbose:
        env["PADHOI_VERBOSE"] = "1"
    res = subprocess.run([sys.executable, "-c", CODE], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    out = res.stdout + res.stderr
    assert ("Warp" in out) == verbose, out
