"""Bad input on the command line is one red line; ``--debug`` brings the traceback back."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PADHOI = [sys.executable, "-c", "from flows.cli import main; main()"]


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*PADHOI, *args], cwd=cwd, capture_output=True, text=True, timeout=120)


def test_a_bad_input_is_one_line_and_debug_shows_the_traceback(tmp_path):
    args = ("objects", "bps", str(tmp_path / "missing.obj"), "--library", str(tmp_path), "--out", "x.npy")
    res = _run(*args, cwd=tmp_path)
    out = res.stdout + res.stderr
    assert res.returncode == 1 and "error:" in out and "no catalog.json" in out
    assert "Traceback" not in out and len([ln for ln in out.splitlines() if ln.strip()]) <= 3  # rich may wrap
    dbg = _run(*args, "--debug", cwd=tmp_path)
    assert dbg.returncode != 0 and "Traceback" in dbg.stdout + dbg.stderr
