"""The perimeter-mav CLI as a user runs it: a real subprocess."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from perimeter_mav.game import solve


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "perimeter_mav.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_solve_json_has_the_contract_keys():
    phi = 0.3 * math.pi
    out = run("solve", "--psi", "0.9", "--phi", repr(phi), "--r", "20", "--R", "10", "--nu", "1", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    for key in ("theta", "beta", "tau_defender", "tau_intruder", "payoff"):
        assert isinstance(data[key], float)
    ref = solve(0.9, phi, 20.0, 10.0, 1.0)
    assert data["theta"] == ref.theta_rad
    assert data["payoff"] == pytest.approx(data["tau_defender"] - data["tau_intruder"])


def test_solve_human_output_and_vd():
    out = run("solve", "--psi", "-0.9", "--phi", "0.5", "--r", "30", "--R", "10", "--nu", "0.5", "--vd", "2")
    assert out.returncode == 0
    assert "theta*" in out.stdout and "payoff" in out.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["solve", "--psi", "0.9", "--phi", "0.5", "--r", "5", "--R", "10", "--nu", "1"], "r=5.0"),
        (["solve", "--psi", "0.9", "--phi", "0.5", "--r", "20", "--R", "10", "--nu", "1.5"], "nu"),
        (["solve", "--psi", "nan", "--phi", "0.5", "--r", "20", "--R", "10", "--nu", "1"], "--psi"),
        (["solve", "--psi", "x", "--phi", "0.5", "--r", "20", "--R", "10", "--nu", "1"], "--psi"),
        (["solve", "--psi", "0.9"], "required"),
        (["frobnicate"], "invalid choice"),
        (["identify"], "exactly one of --vehicle URL, --sim FDM, --sitl STACK"),
        (["identify", "--vehicle", "udpout:127.0.0.1:9", "--sim", "native"], "exactly one of"),
        (["identify", "--vehicle", "udpout:127.0.0.1:9", "--speedup", "2"], "--speedup applies"),
        (["identify", "--vehicle", "udpout:127.0.0.1:9", "--speed", "0"], "speed_mps"),
        (
            ["identify", "--vehicle", "udpout:127.0.0.1:9", "--settle", "0"],
            "settle_s = 0.0: accepted [0.1, 600]",
        ),
        (["identify", "--sitl", "px4", "--lockstep"], "--lockstep is perimeter-sim's"),
        (["experiment", "scale", "--strategies", "optimal,predictive"], "compare experiment only"),
        (["experiment", "compare", "--strategies", "optimal,greedy"], "each once, from baseline"),
        (["experiment", "compare", "--defender-strategy", "predictive"], "scale experiment only"),
        (["demo", "--physics", "perimeter-sim"], "--physics perimeter-sim needs --sitl"),
        (["demo", "--observe", "truth"], "--observe needs --physics perimeter-sim"),
        (["demo", "--sitl", "px4", "--physics", "perimeter-sim", "--speedup", "5"], "(no --speedup)"),
        (
            ["demo", "--sitl", "px4", "--physics", "perimeter-sim", "--sensor-noise", "speed=1"],
            "--sensor-noise",
        ),
        (["demo", "--sitl", "px4", "--physics", "perimeter-sim", "--wind", "gale"], "--wind"),
        (["identify", "--sim", "native", "--physics", "perimeter-sim"], "needs --sitl"),
        (["experiment", "scale", "--physics", "perimeter-sim"], "applies to --model sitl"),
    ],
)
def test_bad_arguments_one_line_exit_2_no_traceback(args, needle):
    out = run(*args)
    assert out.returncode == 2
    assert out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert needle in lines[0]
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (b"[site]\nfence_radius_m = nan\n", "site.fence_radius_m"),
        (b"[site]\nfence_altitude_m = nan\n", "site.fence_altitude_m"),
        (b'[site]\nfence_radius_m = "far"\n', "site.fence_radius_m"),
        (b"name = 'd\xe9fense'\n", "not UTF-8"),
        (None, "is a directory"),
    ],
)
def test_bad_scenario_files_one_line_exit_2(tmp_path, content, needle):
    path = tmp_path
    if content is not None:
        path = tmp_path / "s.toml"
        path.write_bytes(content)
    for command in (
        ["play", str(path), "--defender", "udpout:127.0.0.1:9", "--intruder", "udpout:127.0.0.1:9"],
    ):
        out = run(*command, "--dry-run")
        assert out.returncode == 2, out.stdout + out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], out.stderr
        assert "Traceback" not in out.stderr
