"""A killed run leaves no server behind: the watchdog ends the child server once its starter is SIGKILLed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

from flows.shutdown import guard_ephemeral_server


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not reaped) counts as gone
    with open(f"/proc/{pid}/stat") as fh:
        return fh.read().split(")")[-1].split()[0] != "Z"


def test_sigkill_of_the_starter_ends_its_server(tmp_path):
    """The starter spawns a stand-in 'server' (sleep) and its watchdog, prints the server pid, then is SIGKILLed."""
    script = textwrap.dedent(
        """
        import subprocess, sys, time
        from flows.shutdown import watch
        server = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"], start_new_session=True)
        watch(server.pid)
        print(server.pid, flush=True)
        time.sleep(120)
        """
    )
    starter = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    server_pid = int(starter.stdout.readline())
    assert _alive(server_pid)
    starter.send_signal(signal.SIGKILL)
    starter.wait()
    deadline = time.time() + 10
    while _alive(server_pid) and time.time() < deadline:
        time.sleep(0.2)
    assert not _alive(server_pid), "the server outlived the SIGKILLed process that started it"


def test_guarding_without_a_temporary_server_is_a_no_op():
    assert isinstance(guard_ephemeral_server(), list)
