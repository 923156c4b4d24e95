"""One vehicle's MAVLink endpoint over UDP: its socket, peers, parsing, signing, telemetry, lockstep advances.

:class:`VehicleEndpoint`: one non-blocking UDP socket bound to ``127.0.0.1:PORT`` (or the host given). Every
address that sends a datagram becomes a peer and gets the telemetry streams; each ``--out HOST:PORT`` is
pushed to as well. Each peer has its own parser (pymavlink's ``MAVLink`` used as a pure codec with robust
parsing) so a truncated datagram from one never corrupts another's. Malformed, truncated, wrong-CRC,
unknown and badly signed messages are counted and dropped.

The endpoint handles its datagrams strictly in order. A lockstep advance that steps (MAV_CMD_USER_1) is
parked until the process's server steps it (``sim.server``: with several vehicles, once every lockstep
vehicle has asked); until then the endpoint's later input waits behind it, so each vehicle sees exactly
the order of its own input, whatever the others do. The loop, the clocks and the signals are the
server's.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.mavcodec import FastMAVLink, resign
from perimeter_mav.mavcodec import pack as pack_frame
from perimeter_mav.mavwire import MAV_CMD_LOCKSTEP_ADVANCE, MAV_CMD_LOCKSTEP_RESET, SIGNING_EPOCH_UNIX_S
from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.core import Autopilot
from sim.autopilot.messages import Advance, Reply, Reset, VehicleSetup
from sim.autopilot.protocol import VehicleProtocol
from sim.autopilot.streams import StreamSchedule
from sim.clock import LockstepClock
from sim.vehicle import VehicleState

Address = tuple[str, int]
MAX_PEERS = 32
RCVBUF_BYTES = 1 << 20
# Frames of one loop iteration share datagrams up to this size (below a 1500-byte Ethernet MTU less the
# IP and UDP headers, so that a datagram to another machine is never fragmented)
MAX_DATAGRAM_BYTES = 1400


def _signing_state(key: bytes | None) -> mav.MAVLinkSigning:
    sig = mav.MAVLinkSigning()
    if key is not None:
        sig.secret_key = key
        sig.sign_outgoing = True
        sig.link_id = 0
        sig.timestamp = int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)
    return sig


def _new_parser(sysid: int, signing: mav.MAVLinkSigning) -> mav.MAVLink:
    parser = FastMAVLink(None, srcSystem=sysid, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
    parser.robust_parsing = True
    parser.signing = signing
    return parser


def _reset_parser(parser: mav.MAVLink) -> None:
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mav.HEADER_LEN_V1 + 2


class TelemetryEncoder:
    """Packs the protocol's messages into MAVLink 2 frames (sequence numbers, optional signing)."""

    def __init__(self, protocol: VehicleProtocol, *, signing: mav.MAVLinkSigning | None = None):
        self.protocol = protocol
        self.mav = mav.MAVLink(None, srcSystem=protocol.sysid, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        if signing is not None:
            self.mav.signing = signing
        self.last_frame: bytes | None = None

    def pack(self, msg: mav.MAVLink_message) -> bytes:
        """One message -> one frame; advances the sequence number as ``MAVLink.send`` would."""
        self.mav.srcSystem = self.protocol.sysid
        buf = pack_frame(msg, self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.mav.total_packets_sent += 1
        self.last_frame = buf
        return buf

    def encode_due(self) -> list[bytes]:
        """Frames of every stream message due at the current sim time (and queued STATUSTEXTs)."""
        return [self.pack(m) for m in self.protocol.due_telemetry()]

    def encode_all(self, state: VehicleState | None = None) -> list[bytes]:
        """Frames of one message of every default stream, built from ``state`` (default: the model's).

        Nothing is sent; ``perimeter-mav bench sim`` uses this to cost telemetry encoding.
        """
        self.protocol.telemetry.state_override = state
        try:
            out = []
            for mid in sorted(self.protocol.default_rates_hz):
                m = self.protocol.build(mid)
                if m is not None:
                    out.append(self.pack(m))
            return out
        finally:
            self.protocol.telemetry.state_override = None


@dataclass
class RxCounters:
    """What arrived and what was dropped."""

    datagrams: int = 0
    messages: int = 0
    bad: int = 0  # wrong CRC, bad length, bad prefix, undecodable
    unknown: int = 0  # unknown message id
    truncated: int = 0  # datagram ended inside a frame
    bad_signature: int = 0  # unsigned or wrongly signed while signing is required
    handler_errors: int = 0  # valid frames whose content the autopilot could not use
    encode_errors: int = 0  # replies whose values did not fit the wire format (dropped)
    tick_errors: int = 0  # exceptions inside an autopilot/physics tick (the tick is skipped)
    tx_frames: int = 0
    tx_datagrams: int = 0
    tx_errors: int = 0

    def dropped(self) -> int:
        """All dropped input."""
        return self.bad + self.unknown + self.truncated + self.bad_signature


@dataclass
class _Peer:
    """One link: a client that wrote to us, or an ``--out`` address (``fixed``, never evicted).

    Each link has its own parser, its own outgoing sequence numbers and its own stream rates (as ArduPilot
    keeps them per serial port and PX4 per MAVLink instance), and remembers the frames of the last lockstep
    interval it asked for so that a repeated request is answered again without stepping twice.
    """

    parser: mav.MAVLink
    encoder: TelemetryEncoder
    streams: StreamSchedule
    fixed: bool = False
    last_rx_s: float = 0.0
    gcs_heartbeat_s: float = (
        -math.inf
    )  # sim time of this link's last GCS heartbeat (PX4 sends texts after one)
    last_setpoint_stamp: int = 0  # time_boot_ms of the newest position target from this link
    outbox: list[bytes] = field(default_factory=list)  # frames not sent yet (see VehicleServer._flush)
    burst: list[bytes] | None = None  # frames of the lockstep interval being sent (None: not recording)
    last_burst: list[bytes] = field(default_factory=list)
    last_burst_target_ms: int = -1
    # lockstep: the last command from this link and what it was answered, for a retry at the same instant
    last_command: tuple[object, ...] | None = None
    last_command_replies: list[Reply] = field(default_factory=list)


@dataclass
class EndpointConfig:
    """Where one vehicle listens and pushes, and how it signs."""

    bind: Address = ("127.0.0.1", 14560)
    outs: list[Address] = field(default_factory=list)
    signing_key: bytes | None = None


@dataclass(slots=True)
class _Parked:
    """A lockstep advance waiting for the server to step it, and what of its datagram comes after it."""

    adv: Advance
    addr: Address
    peer: _Peer
    msgs: Sequence[mav.MAVLink_message] = ()  # the advance's datagram: what follows it, from ``rest_from`` on
    rest_from: int = 0


class VehicleEndpoint:
    """The UDP MAVLink endpoint of one simulated vehicle (the server's loop reads its socket)."""

    def __init__(
        self,
        protocol: VehicleProtocol,
        config: EndpointConfig,
        *,
        lockstep: bool,
        rebuild: Callable[[VehicleSetup], VehicleProtocol] | None = None,
        should_stop: Callable[[], bool] = lambda: False,
    ):
        """Bind the socket; the ``--out`` listeners are links from the start.

        ``rebuild`` makes the vehicle anew as at boot with another home / seed (the lockstep reset);
        ``should_stop`` says that the process is stopping (a long advance then ends without its ACK).
        """
        self.rebuild = rebuild
        self.protocol = protocol
        self.autopilot: Autopilot = protocol.autopilot
        self.lockstep = lockstep
        self.budget = LockstepClock()  # lockstep: the ticks granted by the advance being stepped
        self.config = config
        self.should_stop = should_stop
        self.signing = _signing_state(config.signing_key)
        self.encoder = TelemetryEncoder(protocol, signing=self.signing)
        self.counters = RxCounters()
        self.peers: dict[Address, _Peer] = {}
        for addr in config.outs:
            self.peers[addr] = self._new_peer(fixed=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, RCVBUF_BYTES)
            self.sock.bind(config.bind)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.address: Address = self.sock.getsockname()
        #: lockstep: a client has advanced this vehicle since boot or reset, and when it last asked (wall
        #: clock): the server steps the vehicles that are driven, together
        self.driven = False
        self.last_asked_s = 0.0
        self.parked: _Parked | None = None  # the advance waiting for the server
        self._backlog: deque[tuple[bytes, Address]] = deque()  # datagrams that came while parked
        self._last_sig_warn_s = -math.inf
        self._sig_dropped_reported = 0

    # -- sending ----------------------------------------------------------------------------------------
    def _new_peer(self, *, fixed: bool = False) -> _Peer:
        return _Peer(
            _new_parser(self.protocol.sysid, self.signing),
            TelemetryEncoder(self.protocol, signing=self.signing),
            StreamSchedule(
                self.autopilot.tick_s, None if fixed else self.autopilot.t_s, self.protocol.default_rates_hz
            ),
            fixed=fixed,
        )

    def _send_peer(self, addr: Address, peer: _Peer, msgs: Iterable[mav.MAVLink_message]) -> None:
        """Pack ``msgs`` with the link's own sequence numbers and queue them for it (see ``_flush``).

        PX4 sends STATUSTEXT only to a link that sent a GCS heartbeat lately (``statustext_gcs_window_s``).
        """
        window = self.autopilot.flavour.statustext_gcs_window_s
        quiet = window < math.inf and self.autopilot.t_s - peer.gcs_heartbeat_s > window
        for m in msgs:
            if quiet and m.get_msgId() == mav.MAVLINK_MSG_ID_STATUSTEXT:
                continue
            try:
                buf = peer.encoder.pack(m)
            except (struct.error, ValueError, OverflowError, TypeError):
                self.counters.encode_errors += 1
                continue
            if peer.burst is not None:
                peer.burst.append(buf)
            peer.outbox.append(buf)

    def _flush(self) -> None:
        """Send every link's queued frames, packed whole into datagrams of at most MAX_DATAGRAM_BYTES.

        As ArduPilot and PX4 do on UDP, the messages of one loop iteration (here: a tick in realtime, the
        answer to one datagram in lockstep, a whole lockstep interval with its ACK last) share datagrams;
        a frame is never split between two.
        """
        for addr, peer in self.peers.items():
            if peer.outbox:
                self._send_frames(peer.outbox, addr)
                peer.outbox = []

    def _send_frames(self, frames: list[bytes], addr: Address) -> None:
        chunk: list[bytes] = []
        size = 0
        for buf in frames:
            if chunk and size + len(buf) > MAX_DATAGRAM_BYTES:
                self._send_bytes(b"".join(chunk), addr, len(chunk))
                chunk, size = [], 0
            chunk.append(buf)
            size += len(buf)
        if chunk:
            self._send_bytes(b"".join(chunk), addr, len(chunk))

    def _send_bytes(self, buf: bytes, addr: Address, frames: int = 1) -> None:
        try:
            self.sock.sendto(buf, addr)
            self.counters.tx_frames += frames
            self.counters.tx_datagrams += 1
        except OSError:
            self.counters.tx_errors += 1

    def _send_all(self, msgs: list[mav.MAVLink_message]) -> None:
        """The same messages to every link (STATUSTEXTs, parameter echoes)."""
        if msgs:
            for addr, peer in list(self.peers.items()):
                self._send_peer(addr, peer, msgs)

    def _emit_due(self) -> None:
        protocol = self.protocol
        texts = protocol.announcements()
        texts.extend(protocol.drain_statustexts())
        t_s = self.autopilot.t_s
        built: dict[int, mav.MAVLink_message | None] = {}
        for addr, peer in self.peers.items():
            if not texts and not peer.streams.any_due(t_s):
                continue  # most ticks: nothing due on this link
            msgs = protocol.due_streams(peer.streams, built)
            msgs.extend(texts)
            if msgs:
                self._send_peer(addr, peer, msgs)

    # -- receiving --------------------------------------------------------------------------------------
    def _peer(self, addr: Address) -> _Peer:
        peer = self.peers.get(addr)
        if peer is None:
            evictable = [a for a, p in self.peers.items() if not p.fixed]
            if len(self.peers) >= MAX_PEERS and evictable:
                oldest = min(evictable, key=lambda a: self.peers[a].last_rx_s)
                del self.peers[oldest]
            peer = self._new_peer()
            self.peers[addr] = peer
        peer.last_rx_s = time.monotonic()
        return peer

    def handle_datagram(self, data: bytes, addr: Address) -> None:
        """Parse one datagram from ``addr`` and act on every valid message in it, in order.

        While an advance is parked (:attr:`parked`), the datagram waits in the backlog: the vehicle acts on
        its input in the order it came, after the parked advance has stepped (:meth:`resume`).
        """
        if self.parked is not None:
            self._backlog.append((data, addr))
            return
        self._handle(data, addr)

    def _handle(self, data: bytes, addr: Address) -> None:
        c = self.counters
        c.datagrams += 1
        peer = self._peer(addr)
        parser = peer.parser
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # pymavlink raising on input it cannot frame: count and drop, never crash
            msgs = []
            c.bad += 1
        if parser.buf_len() > 0:
            c.truncated += 1
        _reset_parser(parser)
        self._act_on(msgs, addr, peer)

    def _act_on(
        self, msgs: Sequence[mav.MAVLink_message], addr: Address, peer: _Peer, start: int = 0
    ) -> None:
        """Act on a datagram's messages from ``start`` on; if an advance parks, the rest of them wait with it."""
        c = self.counters
        i = start
        n = len(msgs)
        while i < n:
            msg = msgs[i]
            i += 1
            if isinstance(msg, mav.MAVLink_bad_data):
                reason = getattr(msg, "reason", "")
                if "signature" in reason.lower():
                    c.bad_signature += 1
                else:
                    c.bad += 1
                continue
            if isinstance(msg, mav.MAVLink_unknown) or msg.get_type().startswith("UNKNOWN"):
                c.unknown += 1
                continue
            c.messages += 1
            self._dispatch(msg, addr, peer)
            if self.parked is not None:
                self.parked.msgs = msgs
                self.parked.rest_from = i
                return
        self.protocol.telemetry.rx_dropped = c.dropped()
        self.protocol.telemetry.rx_bad_signature = c.bad_signature
        self._maybe_warn_signing()
        self._flush()

    def _maybe_warn_signing(self) -> None:
        dropped = self.counters.bad_signature
        if dropped == self._sig_dropped_reported or self.autopilot.t_s - self._last_sig_warn_s < 5.0:
            return
        self._last_sig_warn_s = self.autopilot.t_s
        self._sig_dropped_reported = dropped
        self.autopilot.say(
            f"Signing required: dropped {dropped} unsigned/bad-signature msgs", mav.MAV_SEVERITY_WARNING
        )
        self._send_all(self.protocol.drain_statustexts())

    def _dispatch(self, msg: mav.MAVLink_message, addr: Address, peer: _Peer) -> None:
        if msg.get_msgId() == mav.MAVLINK_MSG_ID_HEARTBEAT and msg.type == mav.MAV_TYPE_GCS:
            peer.gcs_heartbeat_s = self.autopilot.t_s
        if self.lockstep and msg.get_type().startswith("SET_POSITION_TARGET_"):
            # lockstep: a target older than one already applied from this link (reordered or repeated
            # delivery) is dropped, so that losses and duplicates cannot change the run
            stamp = int(msg.time_boot_ms)
            if stamp and stamp <= peer.last_setpoint_stamp:
                return
            peer.last_setpoint_stamp = stamp or peer.last_setpoint_stamp
        key = None
        if (
            self.lockstep
            and msg.get_type() in ("COMMAND_LONG", "COMMAND_INT")
            and msg.command not in _CLOCK_COMMANDS  # advances and resets are exactly-once by their own rules
        ):
            key = _command_key(msg, self.autopilot.tick_index)
            if getattr(msg, "confirmation", 1) > 0 and key == peer.last_command:
                # lockstep: a retry of the command just answered, at the same sim instant (its ACK was
                # lost): answer it again instead of acting twice, so a lost ACK cannot change the run
                for r in peer.last_command_replies:
                    self._send_peer(addr, peer, [r.msg])
                return
        try:
            replies, advance = self.protocol.handle(msg, peer.streams)
        except Exception as exc:  # a message the handlers did not anticipate: count it, never crash
            self.counters.handler_errors += 1
            self.autopilot.say(f"Rejected {msg.get_type()}: {type(exc).__name__}", mav.MAV_SEVERITY_WARNING)
            replies, advance = [], None
            if msg.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
                ack = mav.MAVLink_command_ack_message(
                    msg.command, mav.MAV_RESULT_FAILED, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                )
                replies = [*(Reply(m, to_all=True) for m in self.protocol.drain_statustexts()), Reply(ack)]
        if key is not None and advance is None:
            peer.last_command = key
            peer.last_command_replies = [r for r in replies if not r.to_all]
        for r in replies:
            if r.to_all:
                self._send_all([r.msg])
            else:
                self._send_peer(addr, peer, [r.msg])
        if isinstance(advance, Reset):
            self._reset(advance, addr)
        elif advance is not None:
            self._advance(advance, addr, peer)

    def _reset(self, directive: Reset, addr: Address) -> None:
        """Lockstep reset: the whole vehicle as at boot at the new home, reseeded; links forgotten.

        Time 0, disarmed, landed, parameters and stream rates as the command line set them, every link but
        the ``--out``s forgotten: a game played after it gives, bit for bit, what a fresh process gives.
        """
        self._flush()  # what the old vehicle said before the reset goes out first
        result = mav.MAV_RESULT_ACCEPTED
        if self.rebuild is None:
            result = mav.MAV_RESULT_FAILED
        else:
            try:
                protocol = self.rebuild(directive.setup)
            except (ValueError, KeyError, OSError) as exc:
                self.autopilot.say(f"Reset failed: {exc}"[:50], mav.MAV_SEVERITY_WARNING)
                self._send_all(self.protocol.drain_statustexts())
                result = mav.MAV_RESULT_FAILED
            else:
                self.protocol, self.autopilot = protocol, protocol.autopilot
                self.encoder = TelemetryEncoder(protocol, signing=self.signing)
                self.peers = {a: self._new_peer(fixed=True) for a, p in self.peers.items() if p.fixed}
                self.counters = RxCounters()
                self.driven = False  # as at boot: the server waits for it once a client advances it
                self._last_sig_warn_s = -math.inf
                self._sig_dropped_reported = 0
                self._emit_due()  # the t = 0 telemetry to the --out listeners, as at boot
                self._flush()
        ack = mav.MAVLink_command_ack_message(
            MAV_CMD_LOCKSTEP_RESET, result, 0, 0, directive.target_system, directive.target_component
        )
        self._send_bytes(TelemetryEncoder(self.protocol, signing=self.signing).pack(ack), addr)

    def _advance_ack(self, adv: Advance, result: int, frames: int) -> mav.MAVLink_message:
        """The advance's COMMAND_ACK: result_param2 = sim time (ms), progress = frames of the interval."""
        return mav.MAVLink_command_ack_message(
            MAV_CMD_LOCKSTEP_ADVANCE,
            result,
            min(frames, 255),
            round(self.autopilot.t_s * 1000.0),
            adv.target_system,
            adv.target_component,
        )

    def _advance(self, adv: Advance, addr: Address, peer: _Peer) -> None:
        """A lockstep advance: parked for the server to step, unless there is nothing to step.

        A repeat is replayed, a stale one ignored, one whose target has not arrived refused, one that
        steps nothing answered at once.
        """
        self.driven = True
        self.last_asked_s = time.monotonic()
        if adv.target_ms is not None:
            if adv.target_ms == peer.last_burst_target_ms and adv.ticks == 0:
                # a repeat: the interval again, nothing stepped (signed frames with fresh signatures: the
                # client's replay protection drops a signed frame whose timestamp it has seen)
                burst = peer.last_burst
                if self.signing.sign_outgoing:
                    burst = [resign(f, self.signing) for f in burst]
                peer.outbox.extend(burst)
                return
            if adv.ticks == 0 and adv.target_ms < round(self.autopilot.t_s * 1000.0):
                return  # a stale repeat of an older interval: the client has moved on
            if adv.setpoint_stamp and adv.setpoint_stamp != peer.last_setpoint_stamp:
                # the client's last position target has not arrived: do not let time move without it
                self._send_peer(addr, peer, [self._advance_ack(adv, mav.MAV_RESULT_TEMPORARILY_REJECTED, 0)])
                return
        if adv.ticks == 0:
            self._step(adv, addr, peer)
            return
        self.parked = _Parked(adv, addr, peer)

    def step_parked(self) -> None:
        """Step the parked advance (the server's call): its ticks, then its interval's frames and ACK."""
        parked = self.parked
        assert parked is not None
        self._step(parked.adv, parked.addr, parked.peer)

    def resume(self) -> None:
        """After :meth:`step_parked`: the rest of the advance's datagram, then the backlog, until one parks."""
        parked, self.parked = self.parked, None
        assert parked is not None
        self._act_on(parked.msgs, parked.addr, parked.peer, parked.rest_from)
        while self._backlog and self.parked is None:
            data, addr = self._backlog.popleft()
            self._handle(data, addr)

    def _step(self, adv: Advance, addr: Address, peer: _Peer) -> None:
        budget = self.budget
        peer.burst = []
        budget.grant(adv.ticks)
        while budget.take():
            budget.granted_ticks -= self.tick(fold_max=budget.granted_ticks)
            if self.should_stop():  # SIGINT/SIGTERM during a long advance: stop now, no ACK
                budget.granted_ticks = 0
                peer.burst = None
                return
        frames, peer.burst = peer.burst, None
        queued = len(peer.outbox)
        self._send_peer(addr, peer, [self._advance_ack(adv, mav.MAV_RESULT_ACCEPTED, len(frames))])
        if adv.target_ms is not None:
            ack = peer.outbox[queued:]  # the ACK's frame (none if it could not be packed)
            peer.last_burst = [*frames, *ack]
            peer.last_burst_target_ms = adv.target_ms

    def tick(self, fold_max: int = 0) -> int:
        """One autopilot tick, then the telemetry that came due; returns how many more ticks were folded in.

        ``fold_max`` (lockstep, the ticks left in the advance): quiet ticks before any link's next telemetry
        may share the model call (``Autopilot.step``), bit for bit the same as ticking them one by one.
        """
        folded = 0
        try:
            if fold_max > 0:
                ap = self.autopilot
                for p in self.peers.values():  # no folding over a tick at which a link's telemetry falls due
                    fold_max = p.streams.quiet_ticks(ap.tick_index, ap.tick_s, fold_max)
                folded = ap.step(fold_max) - 1
            else:
                self.autopilot.step()
        except Exception as exc:  # keep serving; the error is visible in the counters and a STATUSTEXT
            self.counters.tick_errors += 1
            if self.counters.tick_errors in (1, 10, 100, 1000):
                self.autopilot.say(
                    f"Sim tick error: {type(exc).__name__}: {exc}"[:50], mav.MAV_SEVERITY_WARNING
                )
            self.autopilot.tick_index += 1
        self._emit_due()
        if not self.lockstep:
            self._flush()  # lockstep: the interval's frames go out with its ACK
        return folded

    def emit_boot(self) -> None:
        """The telemetry due at t = 0, to the ``--out`` listeners (at the start of the loop)."""
        self._emit_due()
        self._flush()

    def drain_socket(self, budget: int = 512) -> None:
        """Handle what the socket holds (at most ``budget`` datagrams)."""
        for _ in range(budget):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.counters.tx_errors += 1  # e.g. ICMP errors surfacing on recv
                return
            self.handle_datagram(data, addr)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


_CLOCK_COMMANDS = frozenset((MAV_CMD_LOCKSTEP_ADVANCE, MAV_CMD_LOCKSTEP_RESET))


def _command_key(msg: mav.MAVLink_message, tick: int) -> tuple[object, ...]:
    """What identifies a command for the lockstep retry check: its fields (but the confirmation) and when.

    Fields by ``repr`` so that NaN parameters (NAV_TAKEOFF's yaw, ...) compare equal.
    """
    fields = tuple(repr(getattr(msg, f)) for f in msg.get_fieldnames() if f != "confirmation")
    return (msg.get_type(), tick, msg.get_srcSystem(), *fields)


def build_stack(
    model: object,
    *,
    autopilot: str,
    home: GeoOrigin,
    instance: int = 0,
    lockstep: bool = False,
    params: dict[str, float] | None = None,
    sysid: int | None = None,
    ready_after_s: float = 1.0,
) -> VehicleProtocol:
    """Wire a vehicle model into an autopilot flavour and its MAVLink protocol (no sockets).

    ``ready_after_s``: sim time until the simulated EKF passes the pre-arm check (arming before it is
    refused, as on the real stacks); benches that arm at t = 0 pass 0.
    """
    from sim.autopilot.ardupilot import ArduPilotFlavour
    from sim.autopilot.px4 import PX4Flavour

    kind = model.kind  # type: ignore[attr-defined]
    flavour = ArduPilotFlavour(kind) if autopilot == "ardupilot" else PX4Flavour(kind)
    ap = Autopilot(flavour, model, ready_after_s=ready_after_s)  # type: ignore[arg-type]
    if sysid is not None:
        ap.set_param(flavour.sysid_param, sysid)
    for name, value in (params or {}).items():
        ap.set_param(name, value)
    return VehicleProtocol(ap, home, instance=instance, lockstep=lockstep)
