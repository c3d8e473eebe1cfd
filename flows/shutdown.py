"""No orphaned Prefect server: a watchdog ends the ephemeral API server when the process that started it dies.

Prefect starts a temporary API server (uvicorn on 127.0.0.1) as a child of the first process that needs one. A
normal exit or SIGINT/SIGTERM stops it (Prefect's own cleanup); SIGKILL cannot be caught, so the server used to stay
orphaned and listening. ``guard_ephemeral_server`` starts, once per server, a tiny watchdog process in its own
session that polls its parent: once the parent is gone (the watchdog is re-parented), it terminates the server
(SIGTERM, then SIGKILL after 5 s) and exits; it also exits as soon as the server is gone.
"""

from __future__ import annotations

import os
import subprocess
import sys

_WATCHDOG = """
import os, signal, sys, time
parent, server = int(sys.argv[1]), int(sys.argv[2])
def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
while alive(server):
    if os.getppid() != parent or not alive(parent):
        os.kill(server, signal.SIGTERM)
        for _ in range(50):
            if not alive(server):
                break
            time.sleep(0.1)
        else:
            os.kill(server, signal.SIGKILL)
        break
    time.sleep(0.5)
"""

_GUARDED: set[int] = set()


def watch(server_pid: int, parent_pid: int | None = None) -> subprocess.Popen:
    """Start a watchdog that terminates ``server_pid`` once ``parent_pid`` (default: this process) has died."""
    parent = os.getpid() if parent_pid is None else parent_pid
    return subprocess.Popen(
        [sys.executable, "-c", _WATCHDOG, str(parent), str(server_pid)],
        start_new_session=True,  # survives a kill of this process group
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def guard_ephemeral_server() -> list[int]:
    """Watch every ephemeral Prefect server this process started (idempotent); returns the guarded server pids."""
    try:
        from prefect.server.api.server import SubprocessASGIServer
    except ImportError:  # a Prefect without the temporary server
        return []
    pids = []
    for server in list(getattr(SubprocessASGIServer, "_instances", {}).values()):
        proc = getattr(server, "server_process", None)
        if proc is None or proc.poll() is not None:
            continue
        if proc.pid not in _GUARDED:
            watch(proc.pid)
            _GUARDED.add(proc.pid)
        pids.append(proc.pid)
    return pids
