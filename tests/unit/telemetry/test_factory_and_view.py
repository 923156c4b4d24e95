"""make_recorder and view_main: sink selection and the one-line errors, without starting a viewer."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from perimeter_mav.telemetry import NullRecorder, RecorderError, make_recorder, record_result, view_main


def test_no_sink_gives_the_null_recorder() -> None:
    rec = make_recorder(rrd_path=None, rerun=None, rerun_url=None)
    assert isinstance(rec, NullRecorder)
    record_result(rec, {"terminal_event": "breach"})  # a recorder without finish() is left alone
    rec.close()


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(RecorderError, match="expected one of spawn, connect, serve"):
        make_recorder(rrd_path=None, rerun="open", rerun_url=None)
    with pytest.raises(RecorderError, match="only used with --rerun connect"):
        make_recorder(rrd_path=None, rerun="serve", rerun_url="rerun+http://127.0.0.1:1/proxy")


def test_spawn_without_display_fails_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    t0 = time.monotonic()
    with pytest.raises(RecorderError, match="no display"):
        make_recorder(rrd_path=None, rerun="spawn", rerun_url=None)
    assert time.monotonic() - t0 < 1.0


def test_unwritable_rrd_path(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    with pytest.raises(RecorderError, match="cannot write"):
        make_recorder(rrd_path=str(tmp_path / "no" / "such" / "dir.rrd"), rerun=None, rerun_url=None)


def test_view_errors_are_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    assert view_main(str(tmp_path / "missing.rrd"), web=False) == 2
    assert "no such file" in capsys.readouterr().err
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording")
    assert view_main(str(junk), web=True) == 2
    err = capsys.readouterr().err
    assert "not a Rerun recording" in err and err.count("\n") == 1
    rrd = tmp_path / "ok.rrd"
    rrd.write_bytes(b"RRF2" + b"\0" * 16)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert view_main(str(rrd), web=False) == 2
    assert "no display" in capsys.readouterr().err


def test_the_package_does_not_import_rerun() -> None:
    code = (
        "import sys, perimeter_mav.telemetry, perimeter_mav.runner.game_runner, perimeter_mav.cli; "
        "print('rerun' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_connect_to_nothing_fails_at_once() -> None:
    pytest.importorskip("rerun")
    from perimeter_mav.telemetry.viewer import free_port, grpc_url

    t0 = time.monotonic()
    with pytest.raises(RecorderError, match=r"no Rerun viewer at rerun\+http://127\.0\.0\.1:"):
        make_recorder(rrd_path=None, rerun="connect", rerun_url=grpc_url(free_port()))
    with pytest.raises(RecorderError, match=r"expected rerun\+http://HOST:PORT/proxy"):
        make_recorder(rrd_path=None, rerun="connect", rerun_url="http://127.0.0.1:1/")
    assert time.monotonic() - t0 < 5.0
