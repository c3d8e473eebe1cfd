"""Two padhoi runs on one store at once, both through the in-process runner (``padhoi stage``) and through full
Prefect flows (``padhoi run``): both succeed, the key is computed once (the other waits on its lock, then reuses
it), and the store verifies. The Prefect runs also prove that no task result is persisted, even with Prefect's
``PREFECT_RESULTS_PERSIST_BY_DEFAULT`` on: Prefect reads a result file with the serializer the file names (pickle
included), so a persisted result would be code a swapped file could run."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

PADHOI = [sys.executable, "-c", "from flows.cli import main; main()"]


def _two_at_once(cmd: list[str], env: dict[str, str] | None = None) -> list[str]:
    runs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=600)[0] for p in runs]
    assert [p.returncode for p in runs] == [0, 0], outs
    return outs


def _verify(sets: list[str]) -> None:
    verify = subprocess.run(
        [*PADHOI, "artifacts", "verify", *sets], capture_output=True, text=True, timeout=300
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_two_processes_on_one_store_compute_each_key_once(tmp_path):
    sets = ["--set", f"store.root={tmp_path / 'store'}"]
    outs = _two_at_once([*PADHOI, "stage", "objects", "-c", "smoke", *sets])
    statuses = sorted(next((w for w in ("computed", "reused") if w in out), "?") for out in outs)
    assert statuses == ["computed", "reused"], (
        outs
    )  # one computed; the other waited on the key lock, then reused
    _verify(sets)


def test_two_prefect_flows_on_one_store_compute_each_key_once_and_persist_no_result(tmp_path: Path):
    sets = ["--set", f"store.root={tmp_path / 'store'}"]
    results = tmp_path / "prefect-results"
    env = {
        **os.environ,
        "PREFECT_RESULTS_PERSIST_BY_DEFAULT": "true",
        "PREFECT_RESULTS_LOCAL_STORAGE_PATH": str(results),
        "COLUMNS": "200",
    }
    outs = _two_at_once([*PADHOI, "run", "objects", "-c", "smoke", *sets], env)
    statuses = []
    for out in outs:  # the stage table's row: │ objects │ <key> │ <status> │ …
        row = re.search(r"│ objects\s*│ \w+\s*│ (\w+)", out)
        assert row, out
        statuses.append(row.group(1))
    assert sorted(statuses) == ["computed", "reused"], outs  # not by timestamp: the waiting run reused
    _verify(sets)
    assert not [p for p in results.rglob("*") if p.is_file()]  # nothing a swapped file could replace
