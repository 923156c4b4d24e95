"""Live sinks: ``--rerun serve`` (web viewer on 127.0.0.1), ``--rerun connect``, and ``view --web``.

Every server runs in a process group of its own, on free ports, bound to 127.0.0.1; each test checks that
the group is gone afterwards.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import selectors
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pytest.importorskip("rerun")

from mission.bench.recorder import synthetic_tick
from perimeter_mav.telemetry import RecorderError, make_recorder, view_main
from perimeter_mav.telemetry import rerun_recorder as rrec
from perimeter_mav.telemetry.rrd_read import read_rrd
from perimeter_mav.telemetry.viewer import free_port, grpc_url, start_rerun, wait_for_port

pytestmark = pytest.mark.loopback

REPO = Path(__file__).resolve().parents[2]


def _feed(rec: object, n: int = 45) -> None:
    rec.event(0.0, "game start")  # type: ignore[attr-defined]
    rec.scene(R_m=10.0, fence_radius_m=45.0, fence_altitude_m=15.0)  # type: ignore[attr-defined]
    for k in range(n):
        rec.tick(dataclasses.replace(synthetic_tick(k, 0.05, 10.0), t_s=0.05 * (k + 1)))  # type: ignore[attr-defined]


def _group_gone(pgid: int, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


def _non_loopback_ip() -> str | None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("10.255.255.255", 1))  # no packet is sent; picks the outgoing interface
            ip = s.getsockname()[0]
        except OSError:
            return None
    return None if ip.startswith("127.") else ip


def _assert_loopback_only(port: int) -> None:
    ip = _non_loopback_ip()
    if ip is None:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.5)
        assert s.connect_ex((ip, port)) != 0, f"port {port} answers on {ip}: not bound to 127.0.0.1 only"


def test_serve_streams_to_the_web_viewer_and_saves_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = str(tmp_path / "both.rrd")
    rec = make_recorder(rrd_path=path, rerun="serve", rerun_url=None, wait_on_close=False)
    server = rec.server  # type: ignore[attr-defined]
    try:
        url = capsys.readouterr().out.strip().split()[-1]
        assert url == server.url and url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=5) as resp:
            assert resp.status == 200
        _assert_loopback_only(server.web_port)
        _assert_loopback_only(server.grpc_port)
        _feed(rec)
    finally:
        rec.close()
    assert _group_gone(server.proc.pid)
    c = read_rrd(path)
    assert c.row_counts()[rrec.D_BODY] == 45


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # a viewer's --save stream has no footer
def test_connect_streams_to_a_running_viewer(tmp_path: Path) -> None:
    port = free_port()
    saved = tmp_path / "received.rrd"
    proxy = start_rerun(["--serve-grpc", "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)])
    try:
        wait_for_port(port, 20.0, proxy)
        rec = make_recorder(rrd_path=None, rerun="connect", rerun_url=grpc_url(port))
        _feed(rec)
        rec.close()
        deadline = time.monotonic() + 10.0
        rows = 0
        while time.monotonic() < deadline and rows < 45:
            time.sleep(0.3)
            with contextlib.suppress(Exception):
                rows = read_rrd(str(saved)).row_counts().get(rrec.D_BODY, 0)
        assert rows == 45
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proxy.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proxy.wait(5)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proxy.pid, signal.SIGKILL)
    assert _group_gone(proxy.pid)


def _start_view_web(tmp_path: Path) -> tuple[subprocess.Popen[str], str]:
    """``view FILE --web`` in a process group of its own; returns it and the URL it printed."""
    path = str(tmp_path / "view.rrd")
    rec = make_recorder(rrd_path=path, rerun=None, rerun_url=None)
    _feed(rec, 5)
    rec.close()
    code = "import sys; from perimeter_mav.telemetry import view_main; sys.exit(view_main(sys.argv[1], web=True))"
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-c", code, path], stdout=subprocess.PIPE, text=True, env=env, start_new_session=True
    )
    sel = selectors.DefaultSelector()
    assert proc.stdout is not None
    sel.register(proc.stdout, selectors.EVENT_READ)
    line = ""
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and "http://" not in line:
        if sel.select(0.5):
            line = proc.stdout.readline()
            if not line:
                break
    sel.close()
    assert line.startswith("web viewer: http://127.0.0.1:"), line
    return proc, line.split()[2]


def _end(proc: subprocess.Popen[str]) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10)
    if proc.stdout:
        proc.stdout.close()


def test_view_web_prints_the_url_and_stops_on_ctrl_c(tmp_path: Path) -> None:
    proc, url = _start_view_web(tmp_path)
    try:
        with urllib.request.urlopen(url, timeout=5) as resp:
            assert resp.status == 200
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in the terminal reaches the whole foreground group
        assert proc.wait(10) == 0
    finally:
        _end(proc)
    assert _group_gone(proc.pid)


def test_web_viewer_ends_with_its_parent_even_on_kill_9(tmp_path: Path) -> None:
    proc, url = _start_view_web(tmp_path)
    port = int(url.split("//", 1)[1].split("/", 1)[0].rsplit(":", 1)[1])
    try:
        with urllib.request.urlopen(url, timeout=5) as resp:
            assert resp.status == 200
    finally:
        _end(proc)  # SIGKILL: no handler of the viewer's parent runs
    deadline = time.monotonic() + 10.0
    serving = True
    while serving and time.monotonic() < deadline:
        with socket.socket() as s:
            serving = s.connect_ex(("127.0.0.1", port)) == 0
        time.sleep(0.1)
    assert not serving, f"the web viewer still serves on port {port} after its parent was killed"


def test_spawn_with_an_unusable_display_fails_clearly(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    if Path("/tmp/.X11-unix/X97").exists():
        pytest.skip("an X server runs on :97")
    monkeypatch.setenv("DISPLAY", ":97")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    t0 = time.monotonic()
    with pytest.raises(RecorderError, match="viewer exited"):
        make_recorder(rrd_path=str(tmp_path / "x.rrd"), rerun="spawn", rerun_url=None)
    assert time.monotonic() - t0 < 15.0
    rrd = tmp_path / "v.rrd"
    rec = make_recorder(rrd_path=str(rrd), rerun=None, rerun_url=None)
    rec.close()
    assert view_main(str(rrd), web=False) == 2


def test_ctrl_c_mid_game_leaves_a_complete_file(tmp_path: Path) -> None:
    """A process killed by Ctrl-C without closing its recorder: the atexit hook flushes every tick."""
    path = tmp_path / "interrupted.rrd"
    code = f"""
import dataclasses
import sys
from perimeter_mav.telemetry import make_recorder
from mission.bench.recorder import synthetic_tick
rec = make_recorder(rrd_path={str(path)!r}, rerun=None, rerun_url=None)
rec.event(0.0, "game start")
rec.scene(R_m=10.0, fence_radius_m=45.0, fence_altitude_m=15.0)
k = 0
while True:
    k += 1
    rec.tick(dataclasses.replace(synthetic_tick(k, 0.05, 10.0), t_s=0.05 * k, tick=k))
    if k == 37:
        print("37", flush=True)
    if k == 5000:
        raise SystemExit("not interrupted")
"""
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env, start_new_session=True
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "37"
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(20)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        if proc.stdout:
            proc.stdout.close()
    c = read_rrd(str(path))
    rows = c.entities[rrec.D_BODY].rows
    assert len(rows) >= 37
    assert [r["tick"] for r in rows] == list(range(1, len(rows) + 1))  # every tick up to the interrupt
    assert c.row_counts()[rrec.P_PAYOFF] == len(rows)
