"""The link's telemetry state fed by hand (no socket), and the profiles' mode numbering.

Frames are made by pymavlink's own encoder as a vehicle (system 1, component 1) or another client would send
them, decoded by the link's codec, and handed to :meth:`TelemetryState.handle` one by one.
"""

from __future__ import annotations

import math

import pytest

from perimeter_mav.link.channel import LinkCounters
from perimeter_mav.link.errors import LinkError
from perimeter_mav.link.profiles import PROFILES, find_profile, modes_for
from perimeter_mav.link.telemetry_state import TelemetryState, estimator_trusts_position
from perimeter_mav.mavcodec import FastMAVLink
from perimeter_mav.mavwire import mavlink2 as M

US = (255, 190)


class Vehicle:
    """Frames as one MAVLink system sends them, and the link's decoding of them."""

    def __init__(self, sysid: int = 1, compid: int = 1) -> None:
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.reader = FastMAVLink(None, srcSystem=US[0], srcComponent=US[1])

    def msg(self, message: object, *, seq: int | None = None):
        if seq is not None:
            self.mav.seq = seq
        frame = bytes(message.pack(self.mav))  # type: ignore[attr-defined]
        self.mav.seq = (self.mav.seq + 1) % 256
        (decoded,) = self.reader.parse_buffer(frame)
        return decoded

    def heartbeat(self, autopilot: int = M.MAV_AUTOPILOT_ARDUPILOTMEGA, mav_type: int = M.MAV_TYPE_QUADROTOR,
                  custom_mode: int = 4, armed: bool = False, **kw):  # fmt: skip
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        return self.msg(M.MAVLink_heartbeat_message(mav_type, autopilot, base, custom_mode, 4, 3), **kw)

    def position(self, t_ms: int, x: float = 1.0, **kw):
        return self.msg(M.MAVLink_local_position_ned_message(t_ms, x, 2.0, -3.0, 0.1, 0.2, 0.3), **kw)


def state() -> TelemetryState:
    return TelemetryState(name="v", own_id=US, sysid=None, compid=None, counters=LinkCounters(),
                          clock=lambda: 100.0, sensor=None)  # fmt: skip


def test_the_autopilot_heartbeat_makes_the_vehicle_known_and_names_its_profile():
    s, v, gcs = state(), Vehicle(1), Vehicle(255, 190)
    ground_station = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
    assert s.handle(gcs.msg(ground_station)) == 0
    assert s.heartbeat is None and s.flavour == "unknown" and s.mode_name == "?"
    assert s.handle(v.heartbeat(custom_mode=17, armed=True)) == 1
    assert s.target == (1, 1) and s.armed and s.mode_name == "BRAKE"
    assert s.profile is PROFILES["ardupilot-copter"] and s.flavour == "ardupilot"
    assert s.handle(Vehicle(2).heartbeat()) == 0  # another autopilot on the same link: not ours
    assert s.handle(Vehicle(2).position(5000)) == 0 and s.local is None
    assert s.rx_frames == 1 and s.seq_rx_index == {0: 0}


def test_positions_kept_newest_by_vehicle_time_and_nonsense_dropped():
    s, v = state(), Vehicle()
    s.handle(v.heartbeat())
    assert s.handle(v.position(2000)) == 1 and s.local is not None and s.local.seq == 1
    assert s.local.t_vehicle_s == 2.0 and list(s.local.pos_ned_m) == [1.0, 2.0, -3.0]
    s.handle(v.position(1500, x=9.0))  # arrived late: the newer one stays
    assert s.local.t_vehicle_s == 2.0 and s.counters.rx_stale_position == 1
    s.handle(v.position(2500, x=math.nan))
    s.handle(v.position(2600, x=2e6))
    assert s.local.t_vehicle_s == 2.0 and s.counters.rx_bad == 2 and s.positions_accepted == 1


def test_lockstep_dedupe_drops_a_repeated_sequence_number():
    s, v = state(), Vehicle()
    s.dedupe = True
    s.handle(v.heartbeat(seq=10))
    assert s.handle(v.position(1000, seq=11)) == 1
    assert s.handle(v.position(1000, seq=11)) == 0 and s.counters.rx_duplicate == 1
    assert s.rx_frames == 2 and s.seq_rx_index == {10: 0, 11: 1}


def test_answers_to_another_client_are_not_ours():
    s, v = state(), Vehicle()
    s.handle(v.heartbeat())
    cmd = M.MAV_CMD_COMPONENT_ARM_DISARM
    assert s.handle(v.msg(M.MAVLink_command_ack_message(cmd, 0, 0, 0, 42, 1))) == 0  # to system 42
    assert s.handle(v.msg(M.MAVLink_command_ack_message(cmd, 0, 0, 0, 255, 7))) == 0  # our system, other part
    assert cmd not in s.acks
    assert s.handle(v.msg(M.MAVLink_command_ack_message(cmd, 0, 0, 0, *US))) == 1
    assert s.handle(v.msg(M.MAVLink_command_ack_message(cmd, 4, 0, 0, 0, 0))) == 1  # broadcast
    assert [a.result for a in s.acks[cmd]] == [0, 4]
    assert s.counters.rx_messages == 5  # every frame of the vehicle counts as heard from it


def test_statustext_params_and_health_are_kept():
    s, v = state(), Vehicle()
    heard = []
    s.on_statustext = lambda link, st: heard.append((link, st.level, st.text))
    s.handle(v.heartbeat())
    s.handle(v.msg(M.MAVLink_statustext_message(M.MAV_SEVERITY_WARNING, b"PreArm: no GPS")))
    s.handle(v.msg(M.MAVLink_param_value_message(b"WPNAV_SPEED", 500.0, M.MAV_PARAM_TYPE_REAL32, 1, 0)))
    bit = M.MAV_SYS_STATUS_PREARM_CHECK
    s.handle(v.msg(M.MAVLink_sys_status_message(bit, bit, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)))
    assert heard == [(s, "warning", "PreArm: no GPS")]
    assert s.last_statustext(prefix="PreArm").text == "PreArm: no GPS"
    assert s.params == {"WPNAV_SPEED": 500.0} and s.sys_status is not None and s.sys_status.prearm_ok is False


@pytest.mark.parametrize(
    ("autopilot", "mav_type", "mode", "custom_mode", "mask", "params"),
    [  # ArduCopter GUIDED 4, BRAKE 17; Rover GUIDED 15, HOLD 4; PX4 custom_mode = main << 16 | sub << 24
        (M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_QUADROTOR, "GUIDED", 4, 0xFFFFFFFF, (1, 4)),
        (M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_QUADROTOR, "BRAKE", 17, 0xFFFFFFFF, (1, 17)),
        (M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_GROUND_ROVER, "GUIDED", 15, 0xFFFFFFFF, (1, 15)),
        (M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_GROUND_ROVER, "HOLD", 4, 0xFFFFFFFF, (1, 4)),
        (M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR, "OFFBOARD", 6 * 65536, 0xFFFF0000, (1, 6, 0)),
        (M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_GROUND_ROVER, "AUTO.LOITER", 4 * 65536 + 3 * 2**24, 0xFFFF0000, (1, 4, 3)),
    ],
)  # fmt: skip
def test_mode_numbers_of_each_profile(autopilot, mav_type, mode, custom_mode, mask, params):
    modes = modes_for(autopilot, mav_type)
    assert find_profile(autopilot, mav_type).modes is modes
    assert modes.number(mode) == (custom_mode, mask)
    assert modes.name_of(custom_mode) == mode
    assert modes.set_mode_params(mode) == params  # DO_SET_MODE: custom-mode flag (1), then the numbers
    s, v = state(), Vehicle()
    s.handle(v.heartbeat(autopilot, mav_type, custom_mode))
    assert s.in_mode(mode) and s.mode_name == mode
    with pytest.raises(LinkError, match=r"mode 'WARP' unknown; accepted: .*GUIDED|OFFBOARD"):
        s.mode_number("WARP")
    assert modes.set_mode_params("WARP") is None


def test_a_stack_without_a_profile_is_numbered_as_ardupilot_numbers_it():
    s, v = state(), Vehicle()
    s.handle(v.heartbeat(M.MAV_AUTOPILOT_GENERIC, M.MAV_TYPE_GROUND_ROVER, custom_mode=15))
    assert s.profile is None and s.flavour == "unknown" and s.is_rover and s.mode_name == "GUIDED"


def test_every_handler_is_of_a_message_of_the_dialect():
    names = {c.msgname for c in M.mavlink_map.values()}
    assert set(TelemetryState.HANDLERS) <= names


def test_param_values_decoded_by_type_and_the_stacks_integer_encoding():
    from perimeter_mav.link.telemetry_state import decode_param_value, encode_param_value

    for bytewise in (True, False):
        for value, ptype in ((2.0, M.MAV_PARAM_TYPE_INT32), (-7.0, M.MAV_PARAM_TYPE_INT32), (200.0, M.MAV_PARAM_TYPE_UINT8),
                             (1.6, M.MAV_PARAM_TYPE_REAL32)):  # fmt: skip
            raw = encode_param_value(value, ptype, bytewise=bytewise)
            assert decode_param_value(raw, ptype, bytewise=bytewise) == pytest.approx(value)
    assert encode_param_value(2, M.MAV_PARAM_TYPE_INT32, bytewise=True) == pytest.approx(2.8e-45, rel=0.01)
    s, v = state(), Vehicle()
    s.handle(v.heartbeat(autopilot=M.MAV_AUTOPILOT_PX4, custom_mode=6 << 16))
    raw = encode_param_value(3, M.MAV_PARAM_TYPE_INT32, bytewise=True)
    s.handle(v.msg(M.MAVLink_param_value_message(b"GF_ACTION", raw, M.MAV_PARAM_TYPE_INT32, 10, 3)))
    assert s.params["GF_ACTION"] == 3.0 and s.param_types["GF_ACTION"] == M.MAV_PARAM_TYPE_INT32


def test_px4_chunked_statustext_is_joined_and_its_tab_dropped():
    s, v = state(), Vehicle()
    s.handle(v.heartbeat(autopilot=M.MAV_AUTOPILOT_PX4, custom_mode=6 << 16))
    s.handle(
        v.msg(M.MAVLink_statustext_message(2, b"Arming denied: Resolve system health failures firs", 7, 0))
    )
    assert not s.statustexts  # the first chunk waits for the rest
    s.handle(v.msg(M.MAVLink_statustext_message(2, b"t\t", 7, 1)))
    s.handle(v.msg(M.MAVLink_statustext_message(6, b"Failsafe activated\t")))
    assert [st.text for st in s.statustexts] == [
        "Arming denied: Resolve system health failures first",
        "Failsafe activated",
    ]


def test_fence_breach_words_gps_and_fence_status_are_kept():
    s, v = state(), Vehicle()
    s.handle(v.heartbeat())
    s.handle(v.msg(M.MAVLink_statustext_message(5, b"Fence breach cleared")))
    assert s.fence_breach_text is None
    s.handle(v.msg(M.MAVLink_statustext_message(5, b"Max Alt and Polygon fences breached")))
    assert (
        s.fence_breach_text is not None and s.fence_breach_text.text == "Max Alt and Polygon fences breached"
    )
    s.handle(
        v.msg(M.MAVLink_fence_status_message(1, 2, M.FENCE_BREACH_BOUNDARY, 1234, M.FENCE_MITIGATE_NONE))
    )
    assert s.fence_status is not None and s.fence_status.breached and s.fence_status.breach_count == 2
    s.handle(v.msg(M.MAVLink_gps_raw_int_message(0, 3, 0, 0, 0, 121, 200, 0, 0, 10)))
    assert s.gps is not None and (s.gps.fix_type, s.gps.satellites, s.gps.hdop) == (3, 10, 1.21)
    px4 = state()
    px4.handle(v.heartbeat(autopilot=M.MAV_AUTOPILOT_PX4, custom_mode=6 << 16))
    px4.handle(v.msg(M.MAVLink_statustext_message(2, b"Geofence: approaching or outside geofence")))
    assert px4.fence_breach_text is not None


def test_px4s_at_rest_bit_is_no_constant_position_fault():
    # PX4 SIH on the ground with a good GPS position reports 0x3ff: EKF2's CONST_POS_MODE bit is set by
    # vehicle_at_rest too (Ekf::get_ekf_soln_status); ArduPilot's EKF3 sets it only without any aiding
    assert estimator_trusts_position(0x3FF, px4=True)
    assert not estimator_trusts_position(0x3FF)
    assert estimator_trusts_position(0x37F)
    assert not estimator_trusts_position(0x3FF | M.EKF_UNINITIALIZED, px4=True)  # PX4's GPS glitch bit
    assert not estimator_trusts_position(0x3EF, px4=True)  # no absolute horizontal position


def test_the_census_counts_the_vehicles_message_ids_those_the_dialect_lacks_included():
    # which streams a vehicle pushes (runner.streams stops those the game does not read)
    s, v, other = state(), Vehicle(1), Vehicle(7)
    s.handle(v.heartbeat())
    for t in range(3):
        s.handle(v.position(100 * (t + 1)))
    unknown_id = 60002  # PX4 pushes ids this dialect lacks (ESC_INFO in ardupilotmega's pymavlink)
    body = bytes(range(1, 7))
    frame = bytes(
        (0xFD, len(body), 0, 0, 9, 1, 1, unknown_id & 0xFF, unknown_id >> 8 & 0xFF, unknown_id >> 16)
    )
    (odd,) = v.reader.parse_buffer(frame + body + b"\x00\x00")
    s.handle(odd)
    s.handle(other.position(50))  # another system's frames are not this vehicle's streams
    assert s.rx_ids == {M.MAVLINK_MSG_ID_HEARTBEAT: 1, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 3, unknown_id: 1}


@pytest.mark.parametrize("key", ["px4-multicopter", "px4-rover"])
def test_px4s_pre_arm_verdict_is_its_health_bit_alone(key):
    # PX4 (SYS_STATUS.hpp) sets MAV_SYS_STATUS_PREARM_CHECK in the health mask only, while the mode can arm;
    # the masks as PX4 SIH sent them 3 s and 4 s after boot (0x320883f, then 0x1320c83f)
    from perimeter_mav.link.telemetry_state import SysStatus

    px4, ardupilot = PROFILES[key], PROFILES["ardupilot-copter"]
    booting, ready = SysStatus(0x320883F, 0x320883F, 0x320883F), SysStatus(0x320883F, 0x320883F, 0x1320C83F)
    assert px4.prearm_verdict(booting) is False and px4.prearm_verdict(ready) is True
    assert ardupilot.prearm_verdict(ready) is None  # ArduPilot's verdict needs the present bit
    said = SysStatus(M.MAV_SYS_STATUS_PREARM_CHECK, M.MAV_SYS_STATUS_PREARM_CHECK, 0)
    assert px4.prearm_verdict(said) is False and ardupilot.prearm_verdict(said) is False  # present: as said
    assert px4.prearm_verdict(None) is None
