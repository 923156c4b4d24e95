"""The mission protocol: fence items up and down, missions and rally points always empty, FTP refused.

What clients ask at connect, and what a runner uploads before a game, both stacks' ways.

Fences (MAV_MISSION_TYPE_FENCE) are kept and enforced (``fence.py``). An upload: MISSION_COUNT -> the vehicle
asks for each item with the stack's request (ArduPilot the deprecated MISSION_REQUEST, PX4 MISSION_REQUEST_INT)
-> MISSION_ITEM_INT (or MISSION_ITEM) -> MISSION_ACK ACCEPTED after the last, the fence replaced. As the stacks
do: a count of 0 clears; too many items is NO_SPACE (ArduPilot says "Only 64 items are supported"); an upload
while another peer's runs is DENIED (ArduPilot) / ERROR (PX4); an item of a non-global frame is
UNSUPPORTED_FRAME; a circle of radius <= 0 (ArduPilot: "Non-positive circle radius", "Fence validation
failed") or a polygon of fewer than 3 vertices (PX4) is ERROR; an out-of-order item is INVALID_SEQUENCE on
ArduPilot (the upload goes on) and ignored by PX4. Lost messages: the client sends again; the vehicle answers
a repeated item with the request for the next one, a repeated last item with the ACK again, and a repeated
MISSION_COUNT by starting over. A download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST(_INT) ->
MISSION_ITEM_INT as the stack reads an item back (ArduPilot: frame 0, ``current`` 0; PX4: the _INT frame,
``current`` 1 on seq 0). Missions and rally points are always empty (an upload of items: UNSUPPORTED).
MAVLink FTP is not offered: every FILE_TRANSFER_PROTOCOL request is NAKed (FileNotFound), so MAVProxy falls
back to PARAM_REQUEST_LIST.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.core import Autopilot
from sim.autopilot.fence import CIRCLES, FENCE_COMMANDS, FenceItem
from sim.autopilot.messages import Reply, addressed_to, statustexts

if TYPE_CHECKING:
    from sim.autopilot.streams import StreamSchedule

FENCE = mav.MAV_MISSION_TYPE_FENCE
MAX_FENCE_ITEMS = 64
_GLOBAL_FRAMES = (
    mav.MAV_FRAME_GLOBAL,
    mav.MAV_FRAME_GLOBAL_INT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
)
# the _INT variant of a global frame (PX4 reads items back in it)
_INT_FRAME = {
    mav.MAV_FRAME_GLOBAL: mav.MAV_FRAME_GLOBAL_INT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT: mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT: mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
_VERTICES = (mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)

Peer = tuple[int, int]  # (system, component) of the client


@dataclass(slots=True)
class _Upload:
    """A fence upload in progress: who, how many items, those received so far."""

    peer: Peer
    count: int
    items: list[FenceItem] = field(default_factory=list)


class Missions:
    """The mission protocol's answers (fences kept, missions and rally points empty) and the FTP refusal."""

    def __init__(self, autopilot: Autopilot, origin: GeoOrigin) -> None:
        self.autopilot = autopilot
        self.origin = origin
        self.upload: _Upload | None = None
        self.completed: tuple[Peer, int] | None = None  # the last upload finished: its peer and count

    def _for_us(self, msg: mav.MAVLink_message) -> bool:
        return addressed_to(self.autopilot.sysid, msg.target_system, msg.target_component)

    @staticmethod
    def _peer(msg: mav.MAVLink_message) -> Peer:
        return msg.get_srcSystem(), msg.get_srcComponent()

    @staticmethod
    def _mission_ack(msg: mav.MAVLink_message, result: int) -> list[Reply]:
        ack = mav.MAVLink_mission_ack_message(
            msg.get_srcSystem(), msg.get_srcComponent(), result, getattr(msg, "mission_type", 0)
        )
        return [Reply(ack)]

    def _request(self, msg: mav.MAVLink_message, seq: int) -> list[Reply]:
        """Ask the uploader for item ``seq``, with the stack's request message."""
        src, comp = self._peer(msg)
        if self.autopilot.flavour.mission_request_id == mav.MAVLINK_MSG_ID_MISSION_REQUEST:
            return [Reply(mav.MAVLink_mission_request_message(src, comp, seq, FENCE))]
        return [Reply(mav.MAVLink_mission_request_int_message(src, comp, seq, FENCE))]

    # -- download -----------------------------------------------------------------------------------------
    def request_list(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """MISSION_REQUEST_LIST: MISSION_COUNT of the requested type (the fence's items; the others none)."""
        if not self._for_us(msg):
            return []
        mission_type = getattr(msg, "mission_type", 0)
        n = len(self.autopilot.geofence.items) if mission_type == FENCE else 0
        count = mav.MAVLink_mission_count_message(
            msg.get_srcSystem(), msg.get_srcComponent(), n, mission_type
        )
        return [Reply(count)]

    def request_item(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """MISSION_REQUEST / MISSION_REQUEST_INT of a fence item: MISSION_ITEM_INT as the stack reads it back."""
        if not self._for_us(msg) or getattr(msg, "mission_type", 0) != FENCE:
            return []
        items = self.autopilot.geofence.items
        if not 0 <= msg.seq < len(items):
            return self._mission_ack(msg, mav.MAV_MISSION_INVALID_SEQUENCE)
        it = items[msg.seq]
        fl = self.autopilot.flavour
        frame = (
            mav.MAV_FRAME_GLOBAL if fl.mission_frame_back == "zero" else _INT_FRAME.get(it.frame, it.frame)
        )
        current = 1 if fl.mission_current_first and msg.seq == 0 else 0
        z = 0.0 if fl.mission_frame_back == "zero" else it.z
        item = mav.MAVLink_mission_item_int_message(
            msg.get_srcSystem(), msg.get_srcComponent(), msg.seq, frame, it.command, current, 0,
            it.param1, it.param2, it.param3, it.param4, it.x, it.y, z, FENCE,
        )  # fmt: skip
        return [Reply(item)]

    # -- clear, upload --------------------------------------------------------------------------------------
    def clear_all(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """MISSION_CLEAR_ALL: the fence (or, for type ALL on PX4, everything) cleared; ArduPilot refuses ALL."""
        if not self._for_us(msg):
            return []
        mission_type = getattr(msg, "mission_type", 0)
        if mission_type == mav.MAV_MISSION_TYPE_ALL and not self.autopilot.flavour.mission_clears_all_types:
            return self._mission_ack(msg, mav.MAV_MISSION_UNSUPPORTED)
        if mission_type in (FENCE, mav.MAV_MISSION_TYPE_ALL):
            self._store([])
        return self._mission_ack(msg, mav.MAV_MISSION_ACCEPTED)

    def count(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """MISSION_COUNT: a fence upload starts (0: cleared at once); missions and rally points: 0 only."""
        if not self._for_us(msg):
            return []
        fl = self.autopilot.flavour
        if getattr(msg, "mission_type", 0) != FENCE:
            return self._mission_ack(
                msg, mav.MAV_MISSION_ACCEPTED if msg.count == 0 else mav.MAV_MISSION_UNSUPPORTED
            )
        peer = self._peer(msg)
        if self.upload is not None and self.upload.peer != peer:
            return self._mission_ack(msg, fl.mission_busy_result)
        if msg.count > MAX_FENCE_ITEMS:
            if fl.mission_says_errors:
                self.autopilot.say(f"Only {MAX_FENCE_ITEMS} items are supported", mav.MAV_SEVERITY_WARNING)
            return [*self._texts(), *self._mission_ack(msg, mav.MAV_MISSION_NO_SPACE)]
        self.completed = None
        if msg.count == 0:
            self.upload = None
            self._store([])
            return self._mission_ack(msg, mav.MAV_MISSION_ACCEPTED)
        self.upload = _Upload(peer, int(msg.count))  # (a repeated count from the same peer starts over)
        return self._request(msg, 0)

    def item(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """MISSION_ITEM_INT / MISSION_ITEM of a fence upload (see the module docstring)."""
        if not self._for_us(msg) or getattr(msg, "mission_type", 0) != FENCE:
            return []
        peer, up = self._peer(msg), self.upload
        if up is None or up.peer != peer:
            if self.completed is not None and self.completed == (peer, msg.seq + 1):
                return self._mission_ack(
                    msg, mav.MAV_MISSION_ACCEPTED
                )  # the last item again: its ACK was lost
            return []
        expected = len(up.items)
        if msg.seq != expected:
            if msg.seq == expected - 1:
                return self._request(msg, expected)  # a repeat: our request for the next one was lost
            if self.autopilot.flavour.mission_says_errors:  # ArduPilot: INVALID_SEQUENCE, and it goes on
                return [
                    *self._mission_ack(msg, mav.MAV_MISSION_INVALID_SEQUENCE),
                    *self._request(msg, expected),
                ]
            return []  # PX4 ignores it
        result = self._check_item(msg)
        if result != mav.MAV_MISSION_ACCEPTED:
            self.upload = None
            return [*self._texts(), *self._mission_ack(msg, result)]
        up.items.append(_item_of(msg))
        if len(up.items) < up.count:
            return self._request(msg, len(up.items))
        self.upload = None
        result = self._validate(up.items)
        if result == mav.MAV_MISSION_ACCEPTED:
            self._store(up.items)
            self.completed = (peer, up.count)
        return [*self._texts(), *self._mission_ack(msg, result)]

    def _check_item(self, msg: mav.MAVLink_message) -> int:
        if msg.frame not in _GLOBAL_FRAMES:
            return int(mav.MAV_MISSION_UNSUPPORTED_FRAME)
        if msg.command not in FENCE_COMMANDS:
            return int(mav.MAV_MISSION_UNSUPPORTED)
        return int(mav.MAV_MISSION_ACCEPTED)

    def _validate(self, items: list[FenceItem]) -> int:
        """The whole fence: ArduPilot refuses a circle of radius <= 0, PX4 a polygon of fewer than 3 vertices."""
        ap = self.autopilot
        if any(it.command in CIRCLES and not (math.isfinite(it.param1) and it.param1 > 0) for it in items):
            if ap.flavour.mission_says_errors:
                ap.say("Non-positive circle radius", mav.MAV_SEVERITY_WARNING)
                ap.say("Fence validation failed", mav.MAV_SEVERITY_WARNING)
            return int(mav.MAV_MISSION_ERROR)
        vertices = [it for it in items if it.command in _VERTICES]
        if vertices and any(int(it.param1) < 3 for it in vertices):
            return int(mav.MAV_MISSION_ERROR)
        return int(mav.MAV_MISSION_ACCEPTED)

    def _store(self, items: list[FenceItem]) -> None:
        origin = self.origin

        def to_ned(lat: float, lon: float) -> tuple[float, float]:
            ned = origin.to_ned(lat, lon, origin.alt_m)
            return float(ned[0]), float(ned[1])

        self.autopilot.geofence.set_items(items, to_ned)

    def _texts(self) -> list[Reply]:
        return [Reply(m, to_all=True) for m in statustexts(self.autopilot)]

    def file_transfer(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """MAVLink FTP is not offered: NAK every request (FileNotFound) so clients fall back at once."""
        if not self._for_us(msg):
            return []
        req = bytes(msg.payload)
        seq = (int.from_bytes(req[0:2], "little") + 1) & 0xFFFF
        session, opcode = req[2], req[3]
        nak = struct.pack("<HBBBBBBI", seq, session, 129, 1, opcode, 0, 0, 0) + bytes([10])
        payload = list(nak) + [0] * (251 - len(nak))
        return [
            Reply(
                mav.MAVLink_file_transfer_protocol_message(
                    0, msg.get_srcSystem(), msg.get_srcComponent(), payload
                )
            )
        ]


def _item_of(msg: mav.MAVLink_message) -> FenceItem:
    """A received item as kept: MISSION_ITEM_INT's integers, or MISSION_ITEM's degrees scaled to them."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        x, y = round(x * 1e7), round(y * 1e7)
    return FenceItem(
        int(msg.command), int(msg.frame), float(msg.param1), float(msg.param2), float(msg.param3),
        float(msg.param4), int(x), int(y), float(msg.z),
    )  # fmt: skip
