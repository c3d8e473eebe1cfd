"""What a benchmark ran on, for its printed header and BENCHMARKS.md (a plain module the benchmark scripts import)."""

from __future__ import annotations

import os
from pathlib import Path


def machine() -> str:
    """CPU model, core count, the cores this process may run on and the 1-minute load average."""
    model = next(
        (
            ln.split(":", 1)[1].strip()
            for ln in Path("/proc/cpuinfo").read_text().splitlines()
            if "model name" in ln
        ),
        "unknown CPU",
    )
    allowed = ",".join(map(str, sorted(os.sched_getaffinity(0))))
    return f"{model}, {os.cpu_count()} cores, pinned to core(s) {allowed}, load avg (1 min) {os.getloadavg()[0]:.2f}"
