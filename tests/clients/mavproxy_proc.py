"""A MAVProxy process for the tests: its console fed through stdin and read without blocking.

``--cmd`` lines run before the first heartbeat (see ECOSYSTEM-NOTES), so commands are written to MAVProxy's
stdin once it reports what it waits for. MAVProxy runs in its own process group (it ignores Ctrl-C and may
ignore SIGTERM); :meth:`MavProxy.stop` interrupts it first (Ctrl-C: a clean exit that closes its .tlog),
then kills the group.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.conftest import stop_process_group

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which("mavproxy.py")


class MavProxy:
    """One MAVProxy. ``logfile``: write its .tlog there (else ``--no-state``: no files at all)."""

    def __init__(self, master: str, cwd: Path, *extra: str, logfile: Path | None = None):
        assert MAVPROXY is not None
        state = ["--logfile", str(logfile)] if logfile is not None else ["--no-state"]
        self.proc = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master={master}", *state, *extra],
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        assert self.proc.stdout is not None
        os.set_blocking(self.proc.stdout.fileno(), False)
        self.output = ""
        if logfile is not None:
            self.send("set flushlogs 1")  # every packet reaches the file at once (default: buffered)

    def read(self) -> str:
        """Console output so far."""
        try:
            chunk = self.proc.stdout.read()  # type: ignore[union-attr]
        except (TypeError, OSError):
            chunk = None
        if chunk:
            self.output += chunk
        return self.output

    def send(self, line: str) -> None:
        """Type one console command."""
        self.proc.stdin.write(line + "\n")  # type: ignore[union-attr]
        self.proc.stdin.flush()  # type: ignore[union-attr]

    def wait_for(self, text: str, timeout_s: float, *, count: int = 1) -> None:
        """Wait until ``text`` appears on the console (``count`` times)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.read().count(text) >= count:
                return
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy never printed {text!r} x{count}; output:\n{self.output[-3000:]}")

    def stop(self) -> None:
        """Ctrl-C (a clean exit, its logs closed), then kill the whole process group."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
                self.proc.wait(3.0)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                pass
        stop_process_group(self.proc, timeout_s=2.0)
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()
