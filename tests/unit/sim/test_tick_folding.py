"""Folding quiet ticks into one model call (lockstep) gives bit for bit what ticking one by one gives.

Two identical vehicle stacks fly the same script -- arm, take off, targets, a velocity-only phase, then
silence (the setpoint-loss and GCS failsafes fire) -- in 50 ms advances: one ticks one by one, the other
lets ``Autopilot.step`` fold quiet ticks as the lockstep server does. Every telemetry frame, every
STATUSTEXT and the final state must be the same, and the folded one must really have folded.

Fenced, the script flies inside an uploaded inclusion circle and then, at a velocity, out of it: the folding passes over
the stack's fence checks while no boundary is within reach (as many ticks folded as unfenced), and the breach
is found at the same tick as ticking one by one finds it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.mavwire import mavlink2 as M
from sim.autopilot.fence import FenceItem
from sim.mavlink_io import TelemetryEncoder, build_stack
from sim.models import make_vehicle

HOME = GeoOrigin(-35.363261, 149.165230, 584.0)
TICKS_PER_ADVANCE = 5
POS_ONLY = 0b110111111000
VEL_ONLY = 0b110111000111
FENCE_RADIUS_M = 10.0  # the uploaded inclusion circle about home (the script's circle is 8 m)
OUT_MPS = 2.2  # the speed at which it leaves (ArduCopter finds the breach between two advances)


def _stack(kind: str, autopilot: str, fence: bool = False):  # type: ignore[no-untyped-def]
    params = {"FS_GCS_ENABLE": 1.0} if autopilot == "ardupilot" else {"COM_OF_LOSS_T": 1.0}
    if fence and autopilot == "ardupilot":
        params["FENCE_ENABLE"] = 1.0  # (PX4 enforces uploaded items whenever GF_ACTION is not 0)
        params["AVOID_ENABLE"] = 0.0  # (avoidance would stop it inside)
    proto = build_stack(
        make_vehicle(kind, physics_hz=1000.0),
        autopilot=autopilot,
        home=HOME,
        lockstep=True,
        params=params,
        ready_after_s=2.0,
    )
    if autopilot == "ardupilot":
        proto.autopilot.set_param("SYSID_MYGCS", 255)
    if fence:
        circle = FenceItem(
            M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
            M.MAV_FRAME_GLOBAL,
            FENCE_RADIUS_M,
            0.0,
            0.0,
            0.0,
            round(HOME.lat_deg * 1e7),
            round(HOME.lon_deg * 1e7),
            0.0,
        )
        proto.autopilot.geofence.set_items(
            [circle], lambda lat, lon: tuple(HOME.to_ned(lat, lon, HOME.alt_m)[:2])
        )
    now = proto.autopilot.t_s
    proto.streams.set_rate_hz(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20.0, now)
    proto.streams.set_rate_hz(M.MAVLINK_MSG_ID_HEARTBEAT, 5.0, now)
    return proto, TelemetryEncoder(proto)


def _emit(proto, enc, out: list[bytes]) -> None:  # type: ignore[no-untyped-def]
    """What the lockstep server sends after a tick (one link)."""
    msgs = proto.announcements()
    msgs.extend(proto.drain_statustexts())
    msgs = proto.due_streams(proto.streams, {}) + msgs
    out.extend(enc.pack(m) for m in msgs)


def _script(proto, tick: int, autopilot: str, kind: str, fence: bool) -> None:  # type: ignore[no-untyped-def]
    """The inputs arriving before the advance that starts at ``tick``."""
    ap = proto.autopilot
    guided = (4 if kind == "quad" else 15) if autopilot == "ardupilot" else 6
    if tick % 100 == 0 and tick < 2600:
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        hb._header.srcSystem = 255  # from the ground station (SYSID_MYGCS)
        proto.handle(hb)
    if autopilot == "ardupilot" and tick == 300:
        proto.handle(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, guided, 0, 0, 0, 0, 0))
        proto.handle(
            M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        )
        if kind == "quad":
            proto.handle(
                M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 6.0)
            )
    if 800 <= tick < 2000:
        k = (tick - 800) / 100.0
        z = -6.0 if kind == "quad" else 0.0
        if tick < 1600:
            pos = (8.0 * math.cos(0.3 * k), 8.0 * math.sin(0.3 * k), z)
            sp = (POS_ONLY, *pos, 0.0, 0.0, 0.0)
            if fence and tick >= 1300:  # out of the fence (ArduPilot refuses a position target outside it)
                n, e = float(ap.state.pos_ned_m[0]), float(ap.state.pos_ned_m[1])
                r = math.hypot(n, e)
                sp = (VEL_ONLY, 0.0, 0.0, 0.0, OUT_MPS * n / r, OUT_MPS * e / r, 0.0)
        else:  # velocity only: ArduPilot's guided timeout ends it 3 s after the last one
            sp = (VEL_ONLY, 0.0, 0.0, 0.0, 1.5, -0.5, 0.0)
        proto.handle(
            M.MAVLink_set_position_target_local_ned_message(
                round(ap.t_s * 1000) + 1, 1, 1, M.MAV_FRAME_LOCAL_NED, *sp, 0, 0, 0, 0, 0
            )
        )
    if autopilot == "px4" and tick == 850:
        proto.handle(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, guided, 0, 0, 0, 0, 0))
        proto.handle(
            M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        )


class Flight(NamedTuple):
    frames: list[bytes]  # every frame sent
    state: np.ndarray  # the final position, velocity, attitude
    folded: dict[int, int]  # the ticks folded, by advance (its first tick)
    texts: list[str]  # every text said
    breach_time_ms: int  # the fence's last breach (0: none)


def _fly(kind: str, autopilot: str, *, fold: bool, fence: bool = False) -> Flight:
    proto, enc = _stack(kind, autopilot, fence)
    ap = proto.autopilot
    frames: list[bytes] = []
    texts: list[str] = []
    folded: dict[int, int] = {}
    for tick in range(0, 4000, TICKS_PER_ADVANCE):
        folded[tick] = 0
        _script(proto, tick, autopilot, kind, fence)
        texts.extend(t for _, t in ap.statustexts)
        _emit(proto, enc, frames)  # replies' texts, as the server sends them
        left = TICKS_PER_ADVANCE
        while left > 0:
            left -= 1
            if fold:
                n = ap.step(proto.streams.quiet_ticks(ap.tick_index, ap.tick_s, left))  # as the server
                folded[tick] += n - 1
                left -= n - 1
            else:
                ap.step()
            texts.extend(t for _, t in ap.statustexts)
            _emit(proto, enc, frames)
    st = ap.state
    state = np.concatenate([st.pos_ned_m, st.vel_ned_mps, st.quat_wxyz])
    return Flight(frames, state, folded, texts, ap.geofence.breach_time_ms)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
@pytest.mark.parametrize("kind", ["quad", "rover"])
def test_folded_ticks_are_bit_for_bit_the_ticks_one_by_one(kind: str, autopilot: str) -> None:
    one = _fly(kind, autopilot, fold=False)
    many = _fly(kind, autopilot, fold=True)
    texts_one = one.texts
    assert sum(one.folded.values()) == 0
    assert sum(many.folded.values()) > 500  # most ticks of the guided flight were folded
    assert many.texts == texts_one
    assert len(many.frames) == len(one.frames) and many.frames == one.frames
    assert many.state.tobytes() == one.state.tobytes()
    # the script did reach its failsafes (so the folding stopped exactly where they fire)
    failsafe = "GCS Failsafe" if autopilot == "ardupilot" else "offboard"
    assert any(failsafe in t for t in texts_one), texts_one


@pytest.mark.parametrize("composable", [True, False])
def test_only_a_model_whose_steps_compose_is_folded(
    composable: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    proto, _enc = _stack("rover", "ardupilot")
    monkeypatch.setattr(type(proto.autopilot.model), "composable_steps", composable)
    ap = proto.autopilot
    for _ in range(300):  # the estimator gets ready
        ap.step()
    proto.handle(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0))
    proto.handle(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    ap.step()  # (the arming's text is queued: nothing folds on this tick)
    proto.announcements()  # home and origin announced (the estimator became ready): as the server does
    proto.drain_statustexts()
    assert ap.armed and ap.mode.name == "GUIDED"
    taken = [ap.step(4) for _ in range(100)]
    assert set(taken) == ({5} if composable else {1})


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
@pytest.mark.parametrize("kind", ["quad", "rover"])
def test_folding_passes_over_fence_checks_and_stops_at_the_breach(kind: str, autopilot: str) -> None:
    one = _fly(kind, autopilot, fold=False, fence=True)
    many = _fly(kind, autopilot, fold=True, fence=True)
    unfenced = _fly(kind, autopilot, fold=True)
    assert many.texts == one.texts
    assert len(many.frames) == len(one.frames) and many.frames == one.frames
    assert many.state.tobytes() == one.state.tobytes()
    # the vehicle did breach the fence, at the same tick
    assert one.breach_time_ms > 13_000 and many.breach_time_ms == one.breach_time_ms
    assert unfenced.breach_time_ms == 0
    # inside the fence (the 8 m circle, 2 m from the boundary) its checks did not cut the folding short
    inside = range(1000, 1300, TICKS_PER_ADVANCE)
    assert sum(many.folded[t] for t in inside) == sum(unfenced.folded[t] for t in inside) > 0
