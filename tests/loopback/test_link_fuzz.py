"""The runner's receive path under hostile input: malformed and well-framed-but-absurd datagrams from a
"vehicle" over real UDP. The link never raises, counts what it drops, and never keeps a state no
estimator would report (NaN or absurd positions, an origin off the globe, a non-unit quaternion).
"""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav

from perimeter_mav.link import VehicleLink

pytestmark = pytest.mark.loopback

FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.sampled_from([0.0, -0.0, 1e30, -1e30, math.nan, math.inf]),
)
INT32 = st.integers(-(2**31), 2**31 - 1)


def _hostile_messages() -> st.SearchStrategy[mav.MAVLink_message]:
    return st.one_of(
        st.builds(
            mav.MAVLink_local_position_ned_message,
            st.integers(0, 2**32 - 1),
            FLOATS,
            FLOATS,
            FLOATS,
            FLOATS,
            FLOATS,
            FLOATS,
        ),
        st.builds(
            mav.MAVLink_home_position_message,
            INT32,
            INT32,
            INT32,
            FLOATS,
            FLOATS,
            FLOATS,
            st.just([1.0, 0.0, 0.0, 0.0]),
            FLOATS,
            FLOATS,
            FLOATS,
            st.just(0),
        ),
        st.builds(mav.MAVLink_gps_global_origin_message, INT32, INT32, INT32, st.just(0)),
        st.builds(
            mav.MAVLink_attitude_quaternion_message,
            st.integers(0, 2**32 - 1),
            FLOATS,
            FLOATS,
            FLOATS,
            FLOATS,
            FLOATS,
            FLOATS,
            FLOATS,
            st.just([0.0] * 4),
        ),
        st.builds(
            mav.MAVLink_statustext_message,
            st.integers(0, 255),
            st.binary(max_size=50),
            st.integers(0, 65535),
            st.integers(0, 255),
        ),
        st.builds(
            mav.MAVLink_command_ack_message,
            st.integers(0, 65535),
            st.integers(0, 255),
            st.integers(0, 255),
            INT32,
            st.integers(0, 255),
            st.integers(0, 255),
        ),
        st.builds(
            mav.MAVLink_param_value_message,
            st.binary(max_size=16),
            FLOATS,
            st.integers(0, 255),
            st.integers(0, 65535),
            st.integers(0, 65535),
        ),
        st.builds(
            mav.MAVLink_timesync_message, st.integers(-(2**63), 2**63 - 1), st.integers(-(2**63), 2**63 - 1)
        ),
        st.builds(
            mav.MAVLink_heartbeat_message,
            st.integers(0, 255),
            st.integers(0, 255),
            st.integers(0, 255),
            st.integers(0, 2**32 - 1),
            st.integers(0, 255),
            st.just(3),
        ),
        st.builds(mav.MAVLink_extended_sys_state_message, st.integers(0, 255), st.integers(0, 255)),
        st.builds(
            mav.MAVLink_sys_status_message,
            st.integers(0, 2**32 - 1),
            st.integers(0, 2**32 - 1),
            st.integers(0, 2**32 - 1),
            *([st.integers(0, 65535)] * 2),
            st.integers(-32768, 32767),
            st.integers(-128, 127),
            *([st.integers(0, 65535)] * 6),
        ),
    )


class FakeVehicle:
    """A raw UDP socket that plays system 1 toward a VehicleLink listening with udpin."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.addr = ("127.0.0.1", port)
        self.mav = mav.MAVLink(None, srcSystem=1, srcComponent=1)

    def frame(self, msg: mav.MAVLink_message) -> bytes | None:
        try:
            buf = msg.pack(self.mav)
        except Exception:  # values that do not fit the wire format cannot be sent by anyone either
            return None
        self.mav.seq = (self.mav.seq + 1) % 256
        return bytes(buf)

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)


@pytest.fixture(scope="module")
def pair():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    link = VehicleLink(f"udpin:127.0.0.1:{port}", name="vehicle")
    fake = FakeVehicle(port)
    hb = fake.frame(mav.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3))
    assert hb is not None
    fake.send(hb)
    link.wait_until(lambda: link.heartbeat, 2.0, "heartbeat")
    yield link, fake
    link.close()
    fake.sock.close()


def _settle(link: VehicleLink) -> None:
    for _ in range(20):
        link.wait(0.005)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.lists(
        st.one_of(
            _hostile_messages().map(lambda m: ("msg", m)),
            st.binary(min_size=1, max_size=300).map(lambda b: ("raw", b)),
            st.tuples(_hostile_messages(), st.integers(1, 40)).map(lambda t: ("cut", t)),
        ),
        min_size=1,
        max_size=12,
    )
)
def test_hostile_datagrams_never_break_the_link(pair, items):
    link, fake = pair
    for kind, item in items:
        if kind == "raw":
            fake.send(item)
        elif kind == "msg":
            buf = fake.frame(item)
            if buf is not None:
                fake.send(buf)
        else:
            msg, cut = item
            buf = fake.frame(msg)
            if buf is not None:
                fake.send(buf[:cut])  # truncated frame
    _settle(link)
    # whatever it kept is something a vehicle could say
    if link.local is not None:
        assert np.all(np.isfinite(link.local.pos_ned_m)) and np.all(np.isfinite(link.local.vel_ned_mps))
    if link.attitude_q is not None:
        assert abs(float(link.attitude_q @ link.attitude_q) - 1.0) < 0.1
    for origin in (link.origin_geo, link.home[:3] if link.home else None):
        if origin is not None:
            lat, lon, alt = origin
            assert abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(alt)
    # and a sane message right after still gets through
    t_ms = 10_000_000 + link.counters.rx_messages
    good = fake.frame(mav.MAVLink_local_position_ned_message(t_ms, 1.0, 2.0, -3.0, 0.1, 0.0, 0.0))
    assert good is not None
    fake.send(good)
    link.wait_until(
        lambda: link.local is not None and link.local.t_vehicle_s == t_ms / 1000.0, 2.0, "position"
    )
    assert link.local.pos_ned_m.tolist() == [1.0, 2.0, -3.0]
