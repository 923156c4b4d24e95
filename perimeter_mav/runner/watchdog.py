"""Run a program so that it ends when the process that started it ends, whatever killed that one.

    python -m perimeter_mav.runner.watchdog [--cwd DIR] -- PROGRAM [ARGS...]

The watchdog starts PROGRAM in its own process group and waits on two things: PROGRAM exiting (the
watchdog exits with its code) and its own stdin reaching end of file. The launcher keeps a pipe on the
watchdog's stdin that only it holds; when the launcher dies (``kill -9`` included) the kernel closes the
pipe, and the watchdog stops PROGRAM's whole group (SIGTERM, then SIGKILL after 3 s). SIGTERM / SIGINT to
the watchdog do the same. Used for real SITL binaries, which do not watch their parent reliably (PX4).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import selectors
import signal
import subprocess
import sys
import time


def _stop_group(proc: subprocess.Popen[bytes], grace_s: float = 3.0) -> int:
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        while proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)  # what is left of the group
    return proc.wait()


def main(argv: list[str] | None = None) -> int:
    """Run the watched program (see the module docstring)."""
    p = argparse.ArgumentParser(prog="watchdog", description=__doc__.split("\n\n")[0])
    p.add_argument("--cwd", default=None, help="working directory of the program")
    p.add_argument("cmd", nargs=argparse.REMAINDER, help="-- PROGRAM [ARGS...]")
    args = p.parse_args(argv)
    cmd = args.cmd[1:] if args.cmd[:1] == ["--"] else args.cmd
    if not cmd:
        p.error("no program given")
    stop = False

    def on_signal(*_: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    proc = subprocess.Popen(cmd, cwd=args.cwd, stdin=subprocess.DEVNULL, start_new_session=True)
    sel = selectors.DefaultSelector()
    sel.register(sys.stdin.fileno(), selectors.EVENT_READ)
    try:
        while not stop and proc.poll() is None:
            for _ in sel.select(0.2):
                if not os.read(sys.stdin.fileno(), 4096):
                    stop = True  # the launcher is gone
    finally:
        code = _stop_group(proc)
    return code if code >= 0 else 128 - code


if __name__ == "__main__":
    sys.exit(main())
