"""``perimeter-mav bench firmware``: its options (as a user gives them), the demo command it runs, its summary."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mission.bench.firmware import demo_argv, parse_args, summarise


def bench(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "perimeter_mav.cli", "bench", "firmware", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ((), "--sitl"),
        (("--sitl", "betaflight", "--sitl-dir", "."), "invalid choice"),
        (("--sitl", "px4"), "needs --sitl-dir PATH"),
        (("--sitl", "ardupilot", "--sitl-dir", "/nonexistent/ardupilot"), "not a directory"),
        (("--sitl", "ardupilot", "--sitl-dir", ".", "--runs", "1"), "--runs 1: must be >= 2"),
        (("--sitl", "ardupilot", "--sitl-dir", ".", "--speedup", "5"), "--speedup applies to --physics sitl"),
        (
            ("--sitl", "px4", "--sitl-dir", ".", "--physics", "sitl", "--speedup", "0"),
            "--speedup 0.0: must be > 0",
        ),
        (("--sitl", "px4", "--sitl-dir", ".", "--out", "pyproject.toml"), "not a directory"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(args: tuple[str, ...], needle: str) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PMAV_ARDUPILOT_SITL", "PMAV_PX4_SITL")}
    out = bench(*args, env=env)
    assert out.returncode == 2
    assert needle in out.stderr
    assert "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1].startswith("perimeter-mav bench firmware: error:")


def test_the_sitl_dir_comes_from_the_stacks_variable(tmp_path: Path) -> None:
    args = parse_args(["--sitl", "px4"], environ={"PMAV_PX4_SITL": str(tmp_path)})
    assert args.sitl_dir == str(tmp_path)
    assert args.runs == 5 and args.physics == "perimeter-sim"


def test_the_demo_command_is_the_users(tmp_path: Path) -> None:
    j = tmp_path / "r.json"
    lock = parse_args(["--sitl", "ardupilot", "--sitl-dir", str(tmp_path)], environ={})
    assert demo_argv(lock, j)[1:] == [
        "-m", "perimeter_mav.cli", "demo", "--sitl", "ardupilot", "--sitl-dir", str(tmp_path),
        "--physics", "perimeter-sim", "--json", str(j),
    ]  # fmt: skip
    own = parse_args(
        ["--sitl", "px4", "--sitl-dir", str(tmp_path), "--physics", "sitl", "--speedup", "5"], environ={}
    )
    assert demo_argv(own, j)[4:] == [
        "--sitl",
        "px4",
        "--sitl-dir",
        str(tmp_path),
        "--speedup",
        "5",
        "--json",
        str(j),
    ]
    realtime = parse_args(["--sitl", "px4", "--sitl-dir", str(tmp_path), "--physics", "sitl"], environ={})
    assert "--speedup" not in demo_argv(realtime, j) and "--physics" not in demo_argv(realtime, j)


def _run(k: int, ld: float, rtf: float, wall: float, t_final: float = 15.5) -> dict[str, object]:
    return {
        "run": k,
        "winner": "intruder",
        "terminal_event": "breach",
        "t_final_s": t_final,
        "l_d_over_R": ld,
        "error": None,
        "loop_realtime_factor": rtf,
        "command_wall_s": wall,
    }


def test_the_summary_is_spread_medians_and_sameness() -> None:
    runs = [_run(0, 0.20, 5.0, 30.0), _run(1, 0.203, 7.0, 28.0), _run(2, 0.201, 4.0, 35.0)]
    s = summarise(runs)
    assert s["runs"] == s["runs_ok"] == 3
    assert s["l_d_over_R_spread"] == pytest.approx(0.003)
    assert s["l_d_over_R_median"] == 0.201
    assert s["loop_realtime_factor_median"] == 5.0 and s["loop_realtime_factor_min"] == 4.0
    assert s["command_wall_s_median"] == 30.0
    assert s["identical_outcomes"] is False
    same = summarise([_run(0, 0.2, 5.0, 30.0), _run(1, 0.2, 6.0, 31.0)])
    assert same["identical_outcomes"] is True and same["l_d_over_R_spread"] == 0.0


def test_a_failed_run_is_counted_not_summarised() -> None:
    failed = {"run": 1, "error": "the demo exited 1 without a result", "command_wall_s": 3.0}
    s = summarise([_run(0, 0.2, 5.0, 30.0), failed])
    assert s["runs"] == 2 and s["runs_ok"] == 1
    assert s["l_d_over_R"] == [0.2]
    assert summarise([failed]) == {"runs": 1, "runs_ok": 0}
