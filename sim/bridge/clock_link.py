"""The runner's clock link to a physics process: perimeter-sim's lockstep advance, exactly once, over UDP.

The runner talks MAVLink to the firmware for commands and telemetry, as with any autopilot; to the physics
process it sends only lockstep advances (docs/sim-mavlink.md, "The lockstep protocol"): COMMAND_LONG
``MAV_CMD_USER_1`` with ``param3`` = 1 and ``param2`` = the time (ms) to advance TO, or the legacy form
``param1`` = seconds to advance (0: a pure sync). The physics then exchanges that much of the firmware's
frames (each firmware frame is one physics frame of the firmware's clock), and answers the requester with
the interval's messages and the COMMAND_ACK last (``result_param2`` = its time in ms, ``progress`` = the
frames it sent this link in the interval). A repeat (the same target again) is answered with the same
frames and steps nothing; an older target is ignored; a bad one is DENIED.

The interval's messages are the plant's ground truth at its end: LOCAL_POSITION_NED (NED about the
physics' home, ``time_boot_ms`` = the firmware's clock), ATTITUDE_QUATERNION, and once per second of
simulated time a HEARTBEAT and GPS_GLOBAL_ORIGIN (the home): a runner that observes the truth instead of
the firmware's estimate (``--observe truth``) reads them here. Each peer has its own sequence numbers,
so the runner's driver can tell whether an interval arrived whole.
"""

from __future__ import annotations

import math
import socket
from collections.abc import Callable
from dataclasses import dataclass, field

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.mavcodec import FastMAVLink
from perimeter_mav.mavcodec import pack as pack_frame
from perimeter_mav.mavwire import MAV_CMD_LOCKSTEP_ADVANCE
from perimeter_mav.mavwire import mavlink2 as mav
from sim.vehicle import VehicleState

__all__ = ["ADVANCE_MAX_S", "Advance", "ClockLink"]

ADVANCE_MAX_S = 3600.0
MAX_PEERS = 8
RCVBUF_BYTES = 1 << 20


@dataclass(frozen=True, slots=True)
class Advance:
    """An advance to carry out: TO ``target_ms``, for the peer at ``addr``."""

    target_ms: int
    addr: tuple[str, int]
    target_system: int
    target_component: int


@dataclass(slots=True)
class _Peer:
    parser: mav.MAVLink
    encoder: mav.MAVLink
    last_target_ms: int = -1
    last_burst: list[bytes] = field(default_factory=list)


class ClockLink:
    """The clock link's socket and protocol (see the module docstring)."""

    def __init__(
        self,
        bind: tuple[str, int],
        *,
        sysid: int,
        mav_type: int,
        home: GeoOrigin,
        truth: Callable[[], VehicleState],
    ) -> None:
        """Bind ``bind`` (UDP); ``sysid`` / ``mav_type`` for the heartbeat; ``truth``: the plant's state now."""
        self.sysid = sysid
        self.mav_type = mav_type
        self.home = home
        self.truth = truth
        self.t_ms = 0  # the time of the last advance completed (ms)
        self._next_heartbeat_ms = 0
        self.bad = 0  # datagrams or messages that could not be used
        self.peers: dict[tuple[str, int], _Peer] = {}
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
            self.sock.bind(bind)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.address: tuple[str, int] = self.sock.getsockname()

    def fileno(self) -> int:
        """The socket, for the process's selector."""
        return self.sock.fileno()

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    def _peer(self, addr: tuple[str, int]) -> _Peer:
        peer = self.peers.get(addr)
        if peer is None:
            if len(self.peers) >= MAX_PEERS:
                self.peers.pop(next(iter(self.peers)))
            parser = FastMAVLink(None, srcSystem=self.sysid, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
            parser.robust_parsing = True
            encoder = mav.MAVLink(None, srcSystem=self.sysid, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
            peer = self.peers[addr] = _Peer(parser, encoder)
        return peer

    def drain(self) -> list[Advance]:
        """Read what arrived; answer what needs no time at once; return the advances that step, in order."""
        out: list[Advance] = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out
            peer = self._peer(addr)
            try:
                msgs = peer.parser.parse_buffer(data) or []
            except Exception:  # pymavlink raising on input it cannot frame: count and drop
                self.bad += 1
                msgs = []
            peer.parser.buf = bytearray()
            peer.parser.buf_index = 0
            for msg in msgs:
                if msg.get_type() == "COMMAND_LONG" and msg.command == MAV_CMD_LOCKSTEP_ADVANCE:
                    adv = self._advance(msg, addr, peer)
                    if adv is not None:
                        out.append(adv)
                elif msg.get_type() == "BAD_DATA":
                    self.bad += 1

    def _advance(self, msg: mav.MAVLink_message, addr: tuple[str, int], peer: _Peer) -> Advance | None:
        """An advance request: the advance to step, or None (answered already: sync, repeat, stale, denied)."""
        if msg.target_system not in (0, self.sysid):
            return None
        src = msg.get_srcSystem(), msg.get_srcComponent()
        if round(msg.param3) == 1:
            target = msg.param2
            if not (math.isfinite(target) and 0 <= target <= self.t_ms + ADVANCE_MAX_S * 1000.0):
                self._send(addr, peer, [self._ack(src, mav.MAV_RESULT_DENIED, 0)])
                return None
            target_ms = round(target)
            if target_ms == self.t_ms and target_ms == peer.last_target_ms:
                self._send_frames(addr, peer.last_burst)  # a repeat: the same frames again, nothing stepped
                return None
            if target_ms < self.t_ms:
                return None  # a stale duplicate of an older interval
        else:
            dt_s = msg.param1
            if not (math.isfinite(dt_s) and 0.0 <= dt_s <= ADVANCE_MAX_S):
                self._send(addr, peer, [self._ack(src, mav.MAV_RESULT_DENIED, 0)])
                return None
            target_ms = self.t_ms + round(dt_s * 1000.0)
        return Advance(target_ms, addr, *src)

    def finish(self, adv: Advance) -> None:
        """The advance has been stepped: the interval's frames and its ACK to the requester."""
        self.t_ms = adv.target_ms
        peer = self._peer(adv.addr)
        msgs = self._interval_messages()
        frames = [self._pack(peer, m) for m in msgs]
        ack = self._ack((adv.target_system, adv.target_component), mav.MAV_RESULT_ACCEPTED, len(frames))
        frames.append(self._pack(peer, ack))
        peer.last_target_ms, peer.last_burst = adv.target_ms, frames
        self._send_frames(adv.addr, frames)

    def _interval_messages(self) -> list[mav.MAVLink_message]:
        st = self.truth()
        t_boot_ms = round(st.t_s * 1000.0)
        p, v = st.pos_ned_m.tolist(), st.vel_ned_mps.tolist()
        q, w = st.quat_wxyz.tolist(), st.omega_frd_radps.tolist()
        msgs: list[mav.MAVLink_message] = []
        if self.t_ms >= self._next_heartbeat_ms:
            self._next_heartbeat_ms = (self.t_ms // 1000 + 1) * 1000
            msgs.append(
                mav.MAVLink_heartbeat_message(
                    self.mav_type, mav.MAV_AUTOPILOT_GENERIC, 0, 0, mav.MAV_STATE_ACTIVE, 3
                )
            )
            h = self.home
            msgs.append(
                mav.MAVLink_gps_global_origin_message(
                    round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000.0), 0
                )
            )
        msgs.append(mav.MAVLink_local_position_ned_message(t_boot_ms, *p, *v))
        msgs.append(mav.MAVLink_attitude_quaternion_message(t_boot_ms, *q, *w, [0.0, 0.0, 0.0, 0.0]))
        return msgs

    def _ack(self, target: tuple[int, int], result: int, frames: int) -> mav.MAVLink_message:
        return mav.MAVLink_command_ack_message(
            MAV_CMD_LOCKSTEP_ADVANCE, result, min(frames, 255), self.t_ms, *target
        )

    def _pack(self, peer: _Peer, msg: mav.MAVLink_message) -> bytes:
        enc = peer.encoder
        buf = pack_frame(msg, enc)
        enc.seq = (enc.seq + 1) % 256
        return buf

    def _send(self, addr: tuple[str, int], peer: _Peer, msgs: list[mav.MAVLink_message]) -> None:
        self._send_frames(addr, [self._pack(peer, m) for m in msgs])

    def _send_frames(self, addr: tuple[str, int], frames: list[bytes]) -> None:
        try:
            self.sock.sendto(b"".join(frames), addr)
        except OSError:
            self.bad += 1
