"""Soak: 20 runs of a small flow on one store, each SIGKILLed at a random moment or broken by a flipped byte in a
published file between runs; the last, uninterrupted run ends with ``artifacts verify`` clean and the same outputs
as a run that was never interrupted. Slow (~5 min): ``pytest -m slow tests/faults/test_faults_soak.py``, run by
``scripts/test.sh`` (the README test command, CI) after the default suite."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

PADHOI = [sys.executable, "-c", "from flows.cli import main; main()"]


def _cmd(root: Path, *args: str) -> list[str]:
    return [
        *PADHOI,
        *args,
        "--set",
        f"store.root={root / 'store'}",
    ]


def _outputs(root: Path) -> dict[str, str]:
    """sha256 of every published file but manifests (which hold dates and durations), by path in the store."""
    store = root / "store"
    return {
        str(p.relative_to(store)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(store.glob("*/*/**/*"))
        if p.is_file()
        and p.name != "manifest.json"
        and not p.relative_to(store).parts[0].startswith((".", "runs"))
    }


@pytest.mark.slow
def test_twenty_interrupted_runs_end_clean_and_identical(tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    ref, soak = tmp_path / "ref", tmp_path / "soak"
    t0 = time.monotonic()
    assert subprocess.run(_cmd(ref, "run", "objects", "-c", "smoke"), env=env, timeout=600).returncode == 0
    full = (
        time.monotonic() - t0
    )  # one run on this machine now: kills are drawn relative to it (load-independent)
    rng = np.random.default_rng(20261221)
    kills = flips = 0
    for _ in range(20):
        if rng.random() < 0.3 and (soak / "store").exists():  # break a published file between runs
            files = [p for p in (soak / "store").glob("*/*/*") if p.is_file() and p.name != "manifest.json"]
            if files:
                victim = files[int(rng.integers(len(files)))]
                data = bytearray(victim.read_bytes())
                if data:
                    data[int(rng.integers(len(data)))] ^= 0xFF
                    victim.write_bytes(bytes(data))
                    flips += 1
        proc = subprocess.Popen(
            _cmd(soak, "run", "objects", "-c", "smoke"),
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        try:
            proc.wait(timeout=float(rng.uniform(0.1, 1.6)) * full)  # ~40 % finish, the rest are cut
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the run and everything it started, mid-flight
            proc.wait()
            kills += 1
        time.sleep(0.2)
    assert kills >= 5 and flips >= 1, (kills, flips)
    last = subprocess.run(_cmd(soak, "run", "objects", "-c", "smoke"), env=env, timeout=600)
    assert last.returncode == 0
    verify = subprocess.run(
        _cmd(soak, "artifacts", "verify"), env=env, capture_output=True, text=True, timeout=600
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr
    assert _outputs(soak) == _outputs(ref)
