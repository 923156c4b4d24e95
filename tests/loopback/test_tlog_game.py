"""``demo --tlog``: a real lockstep game on two perimeter-sim processes, its .tlog read back and replayed.

Every frame of both links, both directions: what the runner sent (system 255, link bits 3) is exactly what
its links counted as sent, each vehicle's frames carry its own system id and link bits, and both pymavlink's
``mavutil.mavlink_connection`` and ``mavlogdump.py`` read the file. ``perimeter-mav replay`` of it gives
the live result exactly: a lockstep log holds the very samples the runner decided on (the vehicles' clocks
tied by its advances, the game's start by its first game setpoint), judged by the same code; and its
Rerun recording has the live recording's per-tick entities, rows and values.
"""

from __future__ import annotations

import collections
import json
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

from perimeter_mav.link.tlog import LINK_DEFENDER_RX, LINK_INTRUDER_RX, LINK_TX
from perimeter_mav.mavwire import mavlink2 as M

pytestmark = pytest.mark.loopback
REPO = Path(__file__).resolve().parents[2]
MAVLOGDUMP = Path(sys.executable).parent / "mavlogdump.py"


@pytest.fixture(scope="module")
def demo_tlog(tmp_path_factory) -> tuple[Path, dict]:
    d = tmp_path_factory.mktemp("tlog")
    tlog, out = d / "demo.tlog", d / "demo.json"
    proc = subprocess.run(
        [
            *(sys.executable, "-m", "perimeter_mav.cli", "demo", "--tlog", str(tlog)),
            *("--json", str(out), "--rrd", str(d / "live.rrd"), "--quiet"),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"telemetry log written to {tlog}" in proc.stdout
    return tlog, json.loads(out.read_text())


def test_every_frame_of_both_links_both_directions(demo_tlog):
    tlog, result = demo_tlog
    log = mavutil.mavlink_connection(str(tlog))
    by = collections.Counter()
    types: dict[int, collections.Counter] = collections.defaultdict(collections.Counter)
    targets = collections.Counter()
    hb_types = {}
    while (m := log.recv_match()) is not None:
        assert m.get_type() != "BAD_DATA"
        by[(m._link, m.get_srcSystem())] += 1
        types[m.get_srcSystem()][m.get_type()] += 1
        if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            targets[m.target_system] += 1
        if m.get_type() == "HEARTBEAT" and m.get_srcSystem() in (1, 2):
            hb_types[m.get_srcSystem()] = m.type
    # nothing else on the links: each vehicle on its own link bits, everything sent on 3
    assert set(by) == {(LINK_DEFENDER_RX, 1), (LINK_INTRUDER_RX, 2), (LINK_TX, 255)}
    links = result["links"]
    assert by[(LINK_TX, 255)] == links["defender"]["tx_messages"] + links["intruder"]["tx_messages"]
    assert result["tlog"]["frames"] == sum(by.values())
    # received: at least what the links accepted (the file also keeps the duplicates they dropped)
    assert by[(LINK_DEFENDER_RX, 1)] >= links["defender"]["rx_messages"]
    assert by[(LINK_INTRUDER_RX, 2)] >= links["intruder"]["rx_messages"]
    assert hb_types == {1: M.MAV_TYPE_QUADROTOR, 2: M.MAV_TYPE_GROUND_ROVER}
    for sysid in (1, 2):
        for needed in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "GPS_GLOBAL_ORIGIN", "COMMAND_ACK"):
            assert types[sysid][needed] > 0, (sysid, needed)
    # the runner's setpoints to each vehicle, and its lockstep advances
    assert targets[1] > 250 and targets[2] > 250
    assert types[255]["COMMAND_LONG"] > 2 * result["loop"]["ticks"]


def test_mavlogdump_reads_the_game(demo_tlog):
    tlog, _ = demo_tlog
    out = subprocess.run(
        [sys.executable, str(MAVLOGDUMP), "--source-system", "2", "--types", "HEARTBEAT", str(tlog)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    lines = [ln for ln in out.splitlines() if "HEARTBEAT" in ln]
    assert len(lines) > 20
    assert all("type : 10" in ln for ln in lines), lines[:3]  # MAV_TYPE_GROUND_ROVER: the intruder
    sent = subprocess.run(
        [
            sys.executable,
            str(MAVLOGDUMP),
            "--link",
            "3",
            "--types",
            "SET_POSITION_TARGET_LOCAL_NED",
            str(tlog),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    assert sent.count("SET_POSITION_TARGET_LOCAL_NED") > 500


def test_replay_of_the_lockstep_tlog_is_the_live_game(demo_tlog, tmp_path):
    from perimeter_mav.telemetry import rerun_recorder as rrec
    from perimeter_mav.telemetry.rrd_read import read_rrd

    tlog, live = demo_tlog
    out, rrd = tmp_path / "replay.json", tmp_path / "replay.rrd"
    proc = subprocess.run(
        [
            *(sys.executable, "-m", "perimeter_mav.cli", "replay", str(tlog)),
            *("--scenario", str(REPO / "mission" / "demo.toml"), "--json", str(out), "--rrd", str(rrd)),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "intruder wins by breach" in proc.stdout
    r = json.loads(out.read_text())
    assert r["replay"]["clock_offset_from"].startswith("the runner's lockstep advances")
    assert r["replay"]["start_from"].startswith("the runner's first game setpoint")
    assert r["replay"]["origins"] == {"defender": "GPS_GLOBAL_ORIGIN", "intruder": "GPS_GLOBAL_ORIGIN"}
    # the same samples, the same code: the same numbers
    for key in ("winner", "terminal_event", "first_order", "R"):
        assert r[key] == live[key], key
    for key in ("t_final_s", "l_d_over_R", "defender_final_g_m", "intruder_final_g_m"):
        assert r[key] == pytest.approx(live[key], abs=1e-9), key
    assert r["loop"]["ticks"] == live["loop"]["ticks"]
    # the recording: every per-tick entity with one row per tick, the same positions and payoff as live
    got, want = read_rrd(str(rrd)), read_rrd(str(tlog.parent / "live.rrd"))
    for entity in (rrec.D_BODY, rrec.A_BODY, rrec.BREACHING_POINT, rrec.P_PAYOFF, rrec.P_THETA, rrec.P_TIMES):
        assert len(got.entities[entity].rows) == live["loop"]["ticks"], entity
    for entity, component in (
        (rrec.D_BODY, "Transform3D:translation"),
        (rrec.A_BODY, "Transform3D:translation"),
        (rrec.BREACHING_POINT, "Points3D:positions"),
        (rrec.P_PAYOFF, "Scalars:scalars"),
        (rrec.P_THETA, "Scalars:scalars"),
    ):
        assert got.entities[entity].column(component) == want.entities[entity].column(component), entity
        assert [row["sim_time"] for row in got.entities[entity].rows] == pytest.approx(
            [row["sim_time"] for row in want.entities[entity].rows], abs=1e-9
        )
    assert set(want.entities) <= set(got.entities) | {"status/defender/mode", "status/intruder/mode"}
