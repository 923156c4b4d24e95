"""Lockstep protocol: time advances only on request, the ACK comes last, runs are bit-for-bit repeatable."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

pytestmark = pytest.mark.loopback

GUIDED = 4
POS_ONLY = 0b110111111000


def _fly_script(link):
    """Arm, take off, fly to (10, -4, -6); return the LOCAL_POSITION_NED payloads and the last one."""
    payloads: list[bytes] = []
    last = []

    def keep(msgs):
        lp = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
        payloads.extend(bytes(m.get_msgbuf()) for m in lp)  # whole frames: seq, time, position
        last.extend(lp[-1:])
        return msgs

    keep(link.advance(1.5))
    ack, _ = link.command(mav.MAV_CMD_DO_SET_MODE, 1, GUIDED)
    assert ack.result == 0
    ack, _ = link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == 0
    ack, _ = link.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 6.0)
    assert ack.result == 0
    keep(link.advance(6.0))
    link.send(
        mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mav.MAV_FRAME_LOCAL_NED, POS_ONLY, 10.0, -4.0, -6.0, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    for _ in range(10):
        keep(link.advance(1.0))
    return payloads, last[-1]


def test_lockstep_is_deterministic_and_reaches_target(start_sim, lockstep_link):
    runs = []
    for _ in range(2):
        sp = start_sim("--lockstep", "--vehicle", "quad", "--autopilot", "ardupilot")
        assert "clock=lockstep" in sp.ready_line
        link = lockstep_link(sp.port)
        runs.append(_fly_script(link))
        sp.stop()
    (pay_a, _), (pay_b, final) = runs
    assert len(pay_a) > 100
    assert pay_a == pay_b
    assert abs(final.x - 10.0) < 0.3 and abs(final.y + 4.0) < 0.3 and abs(final.z + 6.0) < 0.3


def test_time_stands_still_and_ack_is_last(start_sim, lockstep_link):
    sp = start_sim("--lockstep", "--autopilot", "px4")
    link = lockstep_link(sp.port)
    msgs = link.advance(0.5)
    assert msgs[-1].get_type() == "COMMAND_ACK" and msgs[-1].result_param2 == 500
    times = [m.time_boot_ms for m in msgs if m.get_type() == "ATTITUDE"]
    assert times and max(times) <= 500
    time.sleep(0.5)  # wall time passes, sim time does not
    msgs = link.advance(0.0)
    assert len(msgs) == 1 and msgs[0].result_param2 == 500
    msgs = link.advance(1.0)
    assert msgs[-1].result_param2 == 1500
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(hb) == 1 and hb[0].autopilot == mav.MAV_AUTOPILOT_PX4
    # telemetry of the interval is all before the ack and stamped inside the interval
    times = [m.time_boot_ms for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert len(times) == 10 and min(times) > 500 and max(times) <= 1500


def test_lockstep_advance_refused_in_realtime(start_sim, lockstep_link):
    sp = start_sim("--speedup", "1")
    link = lockstep_link(sp.port)
    ack, msgs = link.command(31010, 1.0)
    assert ack.result == mav.MAV_RESULT_DENIED
    assert any(m.get_type() == "STATUSTEXT" and "realtime" in m.text for m in msgs)


def _rover_script(link):
    link.advance(1.5)
    assert link.command(mav.MAV_CMD_DO_SET_MODE, 1, 6)[0].result == mav.MAV_RESULT_DENIED  # no stream yet
    out = []
    last = None
    for i in range(80):
        link.send(
            mav.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, mav.MAV_FRAME_LOCAL_NED, POS_ONLY, 8.0, 3.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0
            )
        )
        if i == 2:
            assert link.command(mav.MAV_CMD_DO_SET_MODE, 1, 6)[0].result == 0
            assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == 0
        lp = [m for m in link.advance(0.1) if m.get_type() == "LOCAL_POSITION_NED"]
        out += [bytes(m.get_msgbuf()) for m in lp]
        last = lp[-1]
    return out, last


def test_lockstep_rover_px4_is_deterministic(start_sim, lockstep_link):
    runs = []
    for _ in range(2):
        sp = start_sim("--lockstep", "--vehicle", "rover", "--autopilot", "px4")
        runs.append(_rover_script(lockstep_link(sp.port)))
        sp.stop()
    (bytes_a, _), (bytes_b, last) = runs
    assert len(bytes_a) == 80 and bytes_a == bytes_b
    assert abs(last.x - 8.0) < 1.0 and abs(last.y - 3.0) < 1.0


def test_two_vehicles_advance_together(start_sim, lockstep_link):
    """The game runner's pattern: one advance to each vehicle, then read both up to their ACKs."""
    a = lockstep_link(start_sim("--lockstep", "--instance", "0").port, sysid=1)
    b = lockstep_link(start_sim("--lockstep", "--instance", "1", "--vehicle", "rover").port, sysid=2)
    for step in range(1, 21):
        for link in (a, b):
            link.send(mav.MAVLink_command_long_message(link.sysid, 1, 31010, 0, 0.05, 0, 0, 0, 0, 0, 0))
        acks = [
            link.recv_all(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 31010)[-1]
            for link in (a, b)
        ]
        assert [ack.result_param2 for ack in acks] == [50 * step, 50 * step]


@pytest.mark.skipif(not hasattr(__import__("os"), "SCHED_BATCH"), reason="SCHED_BATCH is Linux-only")
def test_lockstep_vehicle_runs_as_a_batch_task_and_a_realtime_one_does_not(start_sim):
    import os

    lockstep = start_sim("--vehicle", "rover", "--lockstep")
    realtime = start_sim("--vehicle", "rover")
    assert os.sched_getscheduler(lockstep.proc.pid) == os.SCHED_BATCH
    assert os.sched_getscheduler(realtime.proc.pid) == os.SCHED_OTHER
