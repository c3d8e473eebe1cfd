"""Two real padhoi processes on one store at once (``padhoi stage objects``: the in-process runner, the code path a
flow's stage task takes): both succeed, the key is computed once (the other waits on its lock, then reuses it), and
the store verifies."""

from __future__ import annotations

import subprocess
import sys

PADHOI = [sys.executable, "-c", "from flows.cli import main; main()"]


def test_two_processes_on_one_store_compute_each_key_once(tmp_path):
    sets = ["--set", f"store.root={tmp_path / 'store'}", "--set", f"store.state_dir={tmp_path / 'state'}"]
    cmd = [*PADHOI, "stage", "objects", "-c", "smoke", *sets]
    runs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for _ in range(2)
    ]
    outs = [p.communicate(timeout=600)[0] for p in runs]
    assert [p.returncode for p in runs] == [0, 0], outs
    statuses = sorted(next((w for w in ("computed", "reused") if w in out), "?") for out in outs)
    assert statuses == ["computed", "reused"], (
        outs
    )  # one computed; the other waited on the key lock, then reused
    verify = subprocess.run(
        [*PADHOI, "artifacts", "verify", *sets], capture_output=True, text=True, timeout=300
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr
