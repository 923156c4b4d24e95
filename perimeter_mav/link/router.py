"""A MAVLink router in the small: both vehicles' telemetry to one ground station, its commands back.

``--gcs URL`` (``udpout:127.0.0.1:14550``, where QGroundControl and MAVProxy listen; also ``udpin:`` and
``tcp:``) opens one ground-station endpoint. What the vehicles send on the game's links is mirrored there
(fed by each link's ``taps``); what the ground station sends is routed to the vehicle it is addressed to, as
mavlink-router and MAVProxy's ``--out`` do: by ``target_system`` (read from the frame without decoding it,
:mod:`.wire`), to both vehicles when it is broadcast (no target, or 0). So QGroundControl or MAVProxy shows
both vehicles during a game and a person can take one over; the runner sees the mode change and ends the
game with ``mode_changed`` (docs/runner.md, "One game, step by step": supervision).

The ground station shares the game's links, so some of its traffic would change what the runner relies
on; the router keeps that out and counts it (:attr:`GcsRouter.dropped`):

- stream-rate requests (REQUEST_DATA_STREAM, SET_MESSAGE_INTERVAL): rates are per link on every autopilot,
  and this link is the runner's; a ground station asking for 4 Hz of everything would slow the positions
  the runner decides on. It sees the telemetry at the rates the runner asked for.
- the ground station's HEARTBEATs: on the game's link a GCS heartbeat means "the runner is alive"
  (ArduPilot's GCS failsafe counts heartbeats from SYSID_MYGCS = 255, and MAVProxy and QGroundControl are
  system 255 too). They could only reach the vehicle while the runner's loop runs, so forwarding them would
  add nothing true; not forwarding them keeps the failsafe's meaning exact.
- frames addressed to the runner itself (its COMMAND_ACKs, system 255 component 190) are not mirrored to
  the ground station; answers addressed to the ground station (its system and component) are ignored by
  the runner's link (``VehicleLink`` drops messages targeted at someone else).

Frames go out as they came (their system id, component id and sequence numbers are the sender's); on a
signed link the ground station must sign with the same key. The router runs inside the runner's loop
(``fileno`` / ``poll`` / ``flush``, the runner's :class:`~perimeter_mav.runner.game_runner.Attachment`):
a lockstep game's telemetry reaches the ground station in bursts, one per tick, and when the runner
exits the ground station loses the vehicles; keep a direct link (a telemetry radio) to fly on.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from perimeter_mav.link.endpoint import Endpoint, Transport, open_transport, parse_endpoint
from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.link.wire import FrameSplitter, header, target
from perimeter_mav.mavwire import mavlink2 as M

_MSG_HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
_MSG_REQUEST_DATA_STREAM = M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM
_COMMANDS = (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT)
_RATE_COMMANDS = (M.MAV_CMD_SET_MESSAGE_INTERVAL,)
STREAM_BACKLOG_BYTES = 1 << 16  # TCP / serial ground station: unsent bytes kept before frames are dropped


@dataclass(slots=True)
class RouterCounters:
    """What went through the router."""

    to_gcs: int = 0  # vehicle frames mirrored to the ground station
    from_gcs: int = 0  # frames received from the ground station
    routed: dict[int, int] = field(default_factory=dict)  # per vehicle system id, frames delivered
    dropped: dict[str, int] = field(default_factory=dict)  # per reason

    def drop(self, reason: str) -> None:
        """Count one frame not forwarded."""
        self.dropped[reason] = self.dropped.get(reason, 0) + 1


class GcsRouter:
    """Mirrors the game's links to one ground station and routes its frames back (module docstring)."""

    def __init__(
        self,
        endpoint: str | Endpoint,
        links: Sequence[VehicleLink],
        *,
        log: Callable[[str], None] = print,
        max_pending_s: float = 0.1,
    ) -> None:
        """Open the ground-station endpoint and tap ``links`` (nothing is sent before a vehicle speaks)."""
        self.endpoint = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
        self.transport: Transport = open_transport(self.endpoint)
        self.links = list(links)
        self.log = log
        self.max_pending_s = max_pending_s
        self.counters = RouterCounters()
        self.gcs_ids: set[tuple[int, int]] = set()  # (sysid, compid) seen from the ground station
        self._gcs_split = FrameSplitter(datagrams=self.transport.datagrams)
        self._pending: list[tuple[bytes, FrameSplitter]] = []
        self._oldest_s = 0.0
        self._said: set[str] = set()
        self._closed = False
        self._backlog = bytearray()  # stream transports: bytes not yet taken by the socket
        for link in self.links:
            link.taps.append(self._tap_for(link))

    # ----------------------------------------------------------------- vehicles -> ground station
    def _tap_for(self, link: VehicleLink) -> Callable[[str, bytes, float], None]:
        splitter = FrameSplitter(datagrams=link.transport.datagrams)

        def _tap(direction: str, data: bytes, now: float) -> None:
            if direction != "rx" or self._closed:
                return  # our own frames and the ground station's are not mirrored
            self._pending.append((data, splitter))
            if len(self._pending) == 1:
                self._oldest_s = now
            elif now - self._oldest_s > self.max_pending_s:
                self.flush()

        return _tap

    def _for_runner_only(self, frame: bytes) -> bool:
        """A frame addressed to one of the runner's links (its ACKs), not to the ground station."""
        ts, tc = target(frame)
        if ts == 0 or (ts, tc) in self.gcs_ids:
            return False
        return any(ts == lk.mav.srcSystem and tc == lk.mav.srcComponent for lk in self.links)

    def flush(self) -> None:
        """Mirror the vehicles' pending frames to the ground station."""
        if not self._pending or self._closed:
            return
        pending, self._pending = self._pending, []
        for data, splitter in pending:
            for frame in splitter.feed(data):
                if self._for_runner_only(frame):
                    self.counters.drop("addressed_to_runner")
                    continue
                self._send_gcs(frame)

    def _send_gcs(self, frame: bytes) -> None:
        """One frame to the ground station, never blocking the runner's loop (a slow one loses frames)."""
        try:
            if self.transport.datagrams:
                self.transport.send(frame)
            else:  # TCP / serial: whole frames only, what the socket does not take now waits (bounded)
                if len(self._backlog) + len(frame) > STREAM_BACKLOG_BYTES:
                    self.counters.drop("gcs_backlog")
                    return
                self._backlog += frame
                self._drain_backlog()
        except OSError as exc:  # the ground station's problem must never become the game's
            self.counters.drop("gcs_send_error")
            self._say_once("send", f"gcs: cannot send to {self.endpoint}: {exc}")
            return
        self.counters.to_gcs += 1

    def _drain_backlog(self) -> None:
        while self._backlog:
            try:
                n = os.write(self.transport.fileno(), self._backlog)
            except BlockingIOError:
                return
            del self._backlog[:n]

    # ----------------------------------------------------------------- ground station -> vehicles
    def fileno(self) -> int | None:
        """The ground-station socket (the runner waits on it too)."""
        return None if self._closed else self.transport.fileno()

    def poll(self) -> None:
        """Route every frame the ground station has sent."""
        if self._closed:
            return
        try:
            chunks = self.transport.recv_all()
            if self._backlog:
                self._drain_backlog()
        except OSError as exc:  # a TCP ground station that went away: the game goes on without it
            self.log(f"gcs: {self.endpoint}: {exc}; the ground station is gone")
            self.counters.drop("gcs_gone")
            self.close()
            return
        for chunk in chunks:
            for frame in self._gcs_split.feed(chunk):
                self._route(frame)

    def _route(self, frame: bytes) -> None:
        c = self.counters
        c.from_gcs += 1
        try:
            h = header(frame)
        except ValueError:
            c.drop("not_mavlink")
            return
        self.gcs_ids.add((h.sysid, h.compid))
        if h.msgid == _MSG_HEARTBEAT:
            c.drop("gcs_heartbeat")
            return
        if h.msgid == _MSG_REQUEST_DATA_STREAM or (h.msgid in _COMMANDS and self._is_rate_command(frame)):
            c.drop("stream_rate_request")
            self._say_once(
                "rates",
                "gcs: the ground station asked for other stream rates: not forwarded (the game's links keep "
                "the runner's rates; it sees them as they are)",
            )
            return
        ts, _ = target(frame)
        if ts == 0:
            dest = self.links
        else:
            dest = [lk for lk in self.links if self._sysid(lk) == ts]
            if len(dest) > 1:
                c.drop("ambiguous_sysid")
                self._say_once(
                    "ambiguous",
                    f"gcs: both vehicles are system {ts}: the ground station's frames for it cannot be routed "
                    "(give one another SYSID_THISMAV / MAV_SYS_ID)",
                )
                return
        if not dest:
            c.drop("no_such_vehicle")
            return
        for lk in dest:
            try:
                lk.send_raw(frame)
            except OSError:
                c.drop("vehicle_send_error")
                continue
            sysid = self._sysid(lk) or 0
            c.routed[sysid] = c.routed.get(sysid, 0) + 1

    @staticmethod
    def _sysid(link: VehicleLink) -> int | None:
        if link.heartbeat is not None:
            return link.heartbeat.sysid
        return link.want_sysid

    @staticmethod
    def _is_rate_command(frame: bytes) -> bool:
        codec = M.MAVLink(None)
        codec.robust_parsing = True
        try:
            msgs = codec.parse_buffer(frame) or []
        except Exception:
            return False
        return any(getattr(m, "command", None) in _RATE_COMMANDS for m in msgs)

    def _say_once(self, key: str, text: str) -> None:
        if key not in self._said:
            self._said.add(key)
            self.log(text)

    # ----------------------------------------------------------------- the end
    def summary(self) -> dict[str, object]:
        """What went through, for the result JSON."""
        c = self.counters
        return {
            "endpoint": str(self.endpoint),
            "to_gcs": c.to_gcs,
            "from_gcs": c.from_gcs,
            "routed": {str(k): v for k, v in sorted(c.routed.items())},
            "dropped": dict(sorted(c.dropped.items())),
            "gcs_systems": sorted(f"{s}:{k}" for s, k in self.gcs_ids),
        }

    def close(self) -> None:
        """Forward what is pending, close the endpoint, stop tapping the links (idempotent)."""
        if self._closed:
            return
        with contextlib.suppress(OSError):
            self.flush()
            if self._backlog:
                self._drain_backlog()
        self._closed = True
        with contextlib.suppress(OSError):
            self.transport.close()
