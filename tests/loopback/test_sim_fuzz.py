"""Well-framed but hostile messages (NaN, inf, huge values, odd frames and ids) never crash or stall it."""

from __future__ import annotations

import math
import random

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

pytestmark = pytest.mark.loopback

WEIRD = [math.nan, math.inf, -math.inf, 1e38, -1e38, 0.0, -1.0, 1.0, 21196.0, 3.5, 2**31, 1e9]
# (31010, the lockstep advance, is left out: a random but valid advance of up to an hour is legitimate work)
COMMANDS = [
    mav.MAV_CMD_COMPONENT_ARM_DISARM,
    mav.MAV_CMD_DO_SET_MODE,
    mav.MAV_CMD_NAV_TAKEOFF,
    mav.MAV_CMD_NAV_LAND,
    mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    mav.MAV_CMD_DO_CHANGE_SPEED,
    mav.MAV_CMD_DO_REPOSITION,
    mav.MAV_CMD_REQUEST_MESSAGE,
    mav.MAV_CMD_SET_MESSAGE_INTERVAL,
    mav.MAV_CMD_GET_MESSAGE_INTERVAL,
    mav.MAV_CMD_DO_FENCE_ENABLE,
    0,
    65535,
]
PARAMS = [b"WPNAV_SPEED", b"GUID_TIMEOUT", b"FENCE_RADIUS", b"MPC_XY_VEL_MAX", b"", b"X" * 16, b"\xff\xfe"]


def _value(rng: random.Random) -> float:
    return rng.choice(WEIRD) if rng.random() < 0.6 else rng.uniform(-1e4, 1e4)


def _messages(rng: random.Random, n: int) -> list:
    out = []
    for _ in range(n):
        k = rng.randrange(8)
        if k == 0:
            out.append(
                mav.MAVLink_command_long_message(
                    1, 1, rng.choice(COMMANDS), 0, *[_value(rng) for _ in range(7)]
                )
            )
        elif k == 1:
            out.append(
                mav.MAVLink_command_int_message(
                    1, 1, rng.randrange(20), rng.choice(COMMANDS), 0, 0, *[_value(rng) for _ in range(4)],
                    rng.randrange(-(2**31), 2**31), rng.randrange(-(2**31), 2**31), _value(rng),
                )
            )  # fmt: skip
        elif k == 2:
            out.append(
                mav.MAVLink_set_position_target_local_ned_message(
                    0, 1, 1, rng.randrange(25), rng.randrange(4096), *[_value(rng) for _ in range(11)]
                )
            )
        elif k == 3:
            out.append(
                mav.MAVLink_set_position_target_global_int_message(
                    0, 1, 1, rng.randrange(25), rng.randrange(4096), rng.randrange(-(2**31), 2**31),
                    rng.randrange(-(2**31), 2**31), *[_value(rng) for _ in range(9)],
                )
            )  # fmt: skip
        elif k == 4:
            out.append(
                mav.MAVLink_param_set_message(1, 1, rng.choice(PARAMS), _value(rng), rng.randrange(11))
            )
        elif k == 5:
            out.append(mav.MAVLink_set_mode_message(1, rng.randrange(256), rng.randrange(2**32)))
        elif k == 6:
            out.append(
                mav.MAVLink_request_data_stream_message(1, 1, rng.randrange(256), rng.randrange(65536), 1)
            )
        else:
            payload = [rng.randrange(256) for _ in range(251)]
            out.append(mav.MAVLink_file_transfer_protocol_message(0, 1, 1, payload))
    return out


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_hostile_messages_do_not_crash(start_sim, lockstep_link, autopilot):
    sp = start_sim("--lockstep", "--autopilot", autopilot)
    link = lockstep_link(sp.port)
    link.advance(1.5)
    rng = random.Random(7)
    for i, msg in enumerate(_messages(rng, 600)):
        link.send(msg)
        if i % 50 == 0:
            msgs = link.advance(0.2)  # keeps time moving with whatever state the fuzz created
            assert msgs[-1].get_type() == "COMMAND_ACK"
    msgs = link.advance(3.0)
    assert sp.proc.poll() is None
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(hb) == 3
    lp = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert lp and all(math.isfinite(v) for m in lp for v in (m.x, m.y, m.z, m.vx, m.vy, m.vz))
    ack, _ = link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)  # force disarm still answered
    assert ack.result == 0
