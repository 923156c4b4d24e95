"""Rerun viewer processes: the native viewer, the web viewer on 127.0.0.1, and ``perimeter-mav view``.

Every listener binds 127.0.0.1. The SDK's ``serve_grpc`` / ``serve_web_viewer`` bind all interfaces and take
no host argument, so servers are started through the ``rerun`` CLI (``--bind 127.0.0.1``), run as
``python -m rerun_cli`` (a wrapper that starts the real binary as its child) in a process group of its own,
which is stopped as a whole. This module does not import the rerun SDK.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

LOOPBACK = "127.0.0.1"
NATIVE_GRACE_S = 1.0  # a native viewer still running this long after opening its port has a window
RRD_MAGIC = b"RRF2"  # the first bytes of every .rrd file written by rerun-sdk 0.41


class RecorderError(RuntimeError):
    """A recording or viewer could not be set up (no display, no rerun-sdk, a server that did not start)."""


def has_display() -> bool:
    """True when a native window can open here (X11 ``DISPLAY`` or ``WAYLAND_DISPLAY`` is set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def require_display(what: str) -> None:
    """Raise :class:`RecorderError` at once when no display exists (``rr.spawn`` would hang, then drop data)."""
    if not has_display():
        raise RecorderError(
            f"{what}: no display (neither DISPLAY nor WAYLAND_DISPLAY is set); "
            "use --rrd PATH to save a recording, or --rerun serve for the web viewer"
        )


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((LOOPBACK, 0))
        return int(s.getsockname()[1])


def wait_for_port(port: int, timeout_s: float, proc: subprocess.Popen[bytes] | None = None) -> None:
    """Wait until 127.0.0.1:``port`` accepts connections; raise :class:`RecorderError` on timeout or exit."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RecorderError(f"rerun exited with status {proc.returncode} before listening on port {port}")
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.2)
            if s.connect_ex((LOOPBACK, port)) == 0:
                return
        time.sleep(0.05)
    raise RecorderError(f"rerun did not listen on {LOOPBACK}:{port} within {timeout_s:g} s")


def grpc_url(port: int) -> str:
    """The gRPC proxy URL an SDK or viewer connects to."""
    return f"rerun+http://{LOOPBACK}:{port}/proxy"


def web_viewer_url(web_port: int, grpc_port: int) -> str:
    """The browser URL of a web viewer that reads the gRPC proxy on ``grpc_port``."""
    return f"http://{LOOPBACK}:{web_port}/?url={urllib.parse.quote(grpc_url(grpc_port), safe='')}"


@dataclass
class RerunProcess:
    """A ``rerun`` CLI child in a process group of its own."""

    proc: subprocess.Popen[bytes]
    grpc_port: int
    web_port: int | None = None

    @property
    def url(self) -> str | None:
        """The web viewer's URL (None for a native viewer)."""
        return None if self.web_port is None else web_viewer_url(self.web_port, self.grpc_port)

    def stop(self, timeout_s: float = 3.0) -> None:
        """Stop the whole process group: SIGINT, then SIGTERM, then SIGKILL."""
        if self.proc.poll() is None:
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, sig)
                try:
                    self.proc.wait(timeout_s)
                    break
                except subprocess.TimeoutExpired:
                    continue
        # the wrapper may be gone while the real binary lingers in the group
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout_s)
        if self.proc.stdin is not None:  # the watchdog's pipe (it has ended the viewer by now)
            with contextlib.suppress(OSError):
                self.proc.stdin.close()


def start_rerun(args: Sequence[str], *, quiet: bool = True) -> subprocess.Popen[bytes]:
    """Start ``python -m rerun_cli ARGS`` under a watchdog, each in a new session (own process group).

    The watchdog (:mod:`perimeter_mav.runner.watchdog`) holds the only other end of a pipe this process
    keeps: when this process ends, however it ends (``kill -9`` included), the viewer ends with it instead
    of serving on as an orphan. The returned process is the watchdog; it exits with the viewer's code.
    """
    env = dict(os.environ)
    env.setdefault("RERUN_ANALYTICS", "0")
    out = subprocess.DEVNULL if quiet else None
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "perimeter_mav.runner.watchdog",
            "--",
            sys.executable,
            "-m",
            "rerun_cli",
            *args,
        ],
        stdin=subprocess.PIPE,
        stdout=out,
        stderr=out,
        start_new_session=True,
        env=env,
    )


def start_web_viewer(
    files: Sequence[str] = (), *, timeout_s: float = 20.0, quiet: bool = True
) -> RerunProcess:
    """The web viewer and a gRPC proxy, both on 127.0.0.1 (free ports); ``files`` are loaded into it."""
    grpc_port, web_port = free_port(), free_port()
    proc = start_rerun(
        [
            "--serve-web",
            "--bind",
            LOOPBACK,
            "--port",
            str(grpc_port),
            "--web-viewer-port",
            str(web_port),
            *files,
        ],
        quiet=quiet,
    )
    rp = RerunProcess(proc, grpc_port, web_port)
    try:
        wait_for_port(grpc_port, timeout_s, proc)
        wait_for_port(web_port, timeout_s, proc)
    except BaseException:
        rp.stop()
        raise
    return rp


def start_native_viewer(files: Sequence[str] = (), *, timeout_s: float = 20.0) -> RerunProcess:
    """The native viewer, its gRPC server on 127.0.0.1 (free port); needs a display."""
    require_display("rerun native viewer")
    grpc_port = free_port()
    proc = start_rerun(
        ["--bind", LOOPBACK, "--port", str(grpc_port), "--expect-data-soon", *files], quiet=False
    )
    rp = RerunProcess(proc, grpc_port)
    try:
        hint = (
            f"(DISPLAY={os.environ.get('DISPLAY')!r}, WAYLAND_DISPLAY={os.environ.get('WAYLAND_DISPLAY')!r} "
            "unusable?)"
        )
        try:
            wait_for_port(grpc_port, timeout_s, proc)
        except RecorderError as exc:
            if proc.poll() is None:
                raise
            raise RecorderError(f"rerun viewer exited with status {proc.returncode} on start {hint}") from exc
        # the viewer may open its port before its window: one that cannot open a window exits just after
        deadline = time.monotonic() + NATIVE_GRACE_S
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                raise RecorderError(f"rerun viewer exited with status {proc.returncode} on start {hint}")
            time.sleep(0.05)
    except BaseException:
        rp.stop()
        raise
    return rp


def check_rrd(path: str) -> Path:
    """The path of a readable .rrd file, or :class:`RecorderError` with one clear line."""
    p = Path(path)
    if not p.is_file():
        raise RecorderError(f"{path}: no such file")
    try:
        with p.open("rb") as f:
            head = f.read(len(RRD_MAGIC))
    except OSError as exc:
        raise RecorderError(f"{path}: cannot read ({exc.strerror})") from exc
    if head != RRD_MAGIC:
        raise RecorderError(f"{path}: not a Rerun recording (.rrd files start with {RRD_MAGIC.decode()})")
    return p


def view_main(path: str, web: bool) -> int:
    """``perimeter-mav view PATH [--web]``: open a saved recording; 0 when closed, 2 on a clear error.

    Native: starts the viewer on the file and waits until its window is closed. Web: serves the web viewer on
    127.0.0.1, prints its URL and blocks until Ctrl-C, then stops the viewer's process group.
    """
    try:
        p = check_rrd(path)
        rp = start_web_viewer([str(p)]) if web else start_native_viewer([str(p)])
    except RecorderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        if rp.url is not None:
            print(f"web viewer: {rp.url}  (serving {p} on {LOOPBACK}; Ctrl-C to stop)", flush=True)
        rc = rp.proc.wait()
        if rc not in (0, -signal.SIGINT):
            print(f"error: rerun viewer exited with status {rc}", file=sys.stderr)
            return 2
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        rp.stop()
