"""The MAVLink mission protocol over one link: download, upload and clear a vehicle's fence (or mission).

One transaction at a time, with the spec's timeouts and retries (mavlink devguide, "Mission Protocol"):

- **download**: MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT for each seq -> MISSION_ITEM_INT;
  our MISSION_ACK ACCEPTED at the end;
- **upload**: MISSION_COUNT -> the vehicle asks for each item (ArduPilot with the deprecated MISSION_REQUEST,
  PX4 with MISSION_REQUEST_INT: both are answered with MISSION_ITEM_INT) -> MISSION_ACK; a count of 0 clears;
- **clear**: MISSION_CLEAR_ALL -> MISSION_ACK.

A request that gets no answer is sent again (the last message of the transaction); an error ACK ends it with
:class:`MissionError` naming the stage and the result (ArduPilot's INVALID_SEQUENCE is not final: it goes on
asking). The items read back are not what was uploaded field for field: ArduPilot returns frame 0 and
``current`` 0, PX4 the _INT frame and ``current`` 1 on seq 0; :meth:`MissionItem.same_as` compares what the
vehicle keeps (the command, param1 as a float32, x, y). The answers arrive through the link's telemetry
state (``mission_inbox``, filled by its MISSION_* handlers); nothing here reads a socket.

:class:`MissionLink` (a room of the link, on :class:`~perimeter_mav.link.commands.CommandLink`) holds the
three transactions as methods: ``download_mission``, ``upload_mission``, ``clear_mission``.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from perimeter_mav.link.commands import CommandLink, enum_name
from perimeter_mav.link.errors import LinkError
from perimeter_mav.mavwire import mavlink2 as M

Message = Any  # pymavlink's MAVLink_message: the library is untyped, so its fields are Any

FENCE = M.MAV_MISSION_TYPE_FENCE
ANSWER_TIMEOUT_S = 1.5  # the spec's timeout for MISSION_COUNT / REQUEST_LIST / CLEAR_ALL
ITEM_TIMEOUT_S = 0.5  # an item on a radio (the spec: 250 ms on a fast link)
RETRIES = 8  # (the spec's 5 leaves 0.2 % of a message's exchanges lost on a link that loses 20 % each way)
FINAL_LATER = (M.MAV_MISSION_INVALID_SEQUENCE,)  # error ACKs after which ArduPilot goes on asking


class MissionError(LinkError):
    """A mission transaction refused or unanswered; names the vehicle, the stage and the result."""


def _f32(value: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One MISSION_ITEM_INT: a command with its parameters, x / y (1e7 degrees in a global frame), z."""

    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    frame: int = M.MAV_FRAME_GLOBAL_INT

    def same_as(self, other: MissionItem) -> bool:
        """What the vehicle keeps of an item is the same: command, param1 (as a float32), x, y."""
        return (
            self.command == other.command
            and _f32(self.param1) == _f32(other.param1)
            and self.x == other.x
            and self.y == other.y
        )

    def describe(self) -> str:
        """``FENCE_CIRCLE_INCLUSION r=45 m at -35.3632610, 149.1652300`` (what an item is, in a line)."""
        name = enum_name("MAV_CMD", self.command).removeprefix("MAV_CMD_NAV_")
        if self.command in (M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            return f"{name} r={self.param1:g} m at {self.x / 1e7:.7f}, {self.y / 1e7:.7f}"
        return f"{name} p1={self.param1:g} at {self.x / 1e7:.7f}, {self.y / 1e7:.7f}"

    @classmethod
    def of(cls, msg: Message) -> MissionItem:
        """The item a MISSION_ITEM_INT carries."""
        return cls(
            int(msg.command),
            float(msg.param1),
            float(msg.param2),
            float(msg.param3),
            float(msg.param4),
            int(msg.x),
            int(msg.y),
            float(msg.z),
            int(msg.frame),
        )


def fence_circle(lat_deg: float, lon_deg: float, radius_m: float, *, inclusion: bool = True) -> MissionItem:
    """A circular fence about a point: the vehicle must stay inside (``inclusion``) or outside it."""
    command = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if inclusion else M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
    return MissionItem(command, float(radius_m), x=round(lat_deg * 1e7), y=round(lon_deg * 1e7))


def same_items(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> bool:
    """Two lists of items the vehicle would keep alike (:meth:`MissionItem.same_as`, in order)."""
    return len(a) == len(b) and all(x.same_as(y) for x, y in zip(a, b, strict=True))


class _Transaction:
    """One transaction's waiting: the answers of one mission type, the last message sent again on silence."""

    def __init__(self, link: CommandLink, mission_type: int, what: str) -> None:
        self.link, self.mission_type, self.what = link, mission_type, what
        self.sysid, self.compid = link.target
        self.last: Message | None = None
        link.mission_inbox.clear()

    def send(self, msg: Message) -> None:
        self.last = msg
        self.link.send(msg)

    def expect(self, accept: Callable[[Message], bool], timeout_s: float, stage: str) -> Message:
        """The first answer ``accept`` takes (others of this type dropped); the last message again on silence."""
        inbox = self.link.mission_inbox

        def take() -> Message | None:
            while inbox:
                msg = inbox.popleft()
                if getattr(msg, "mission_type", 0) == self.mission_type and accept(msg):
                    return msg
            return None

        for _ in range(RETRIES + 1):
            got = self.link._wait_answer(timeout_s, take)
            if got is not None:
                return got
            if self.last is not None:
                self.link.send(self.last)
        raise MissionError(
            f"{self.link.name}: {self.what}: no answer to {stage} after {RETRIES + 1} attempts "
            f"({self.link.diagnose_silence(stage)})"
        )

    def refused(self, ack: Message, stage: str) -> MissionError:
        said = self.link.last_statustext()
        why = f' (the autopilot\'s last message: "{said.text}")' if said is not None else ""
        return MissionError(
            f"{self.link.name}: {self.what} refused at {stage} with "
            f"{enum_name('MAV_MISSION_RESULT', int(ack.type))}{why}"
        )


def _item_answer(seq: int) -> Callable[[Message], bool]:
    return lambda m: bool(m._type == "MISSION_ITEM_INT" and m.seq == seq)


class MissionLink(CommandLink):
    """A vehicle connection that transfers missions and fences (module docstring); one at a time."""

    def download_mission(
        self, mission_type: int = FENCE, *, timeout_s: float = ANSWER_TIMEOUT_S
    ) -> list[MissionItem]:
        """The items of ``mission_type`` on the vehicle (the fence by default), in order."""
        tr = _Transaction(
            self, mission_type, "fence download" if mission_type == FENCE else "mission download"
        )
        tr.send(self.mav.mission_request_list_encode(tr.sysid, tr.compid, mission_type))
        count_msg = tr.expect(lambda m: m._type == "MISSION_COUNT", timeout_s, "MISSION_REQUEST_LIST")
        items: list[MissionItem] = []
        for seq in range(int(count_msg.count)):
            tr.send(self.mav.mission_request_int_encode(tr.sysid, tr.compid, seq, mission_type))
            item = tr.expect(_item_answer(seq), ITEM_TIMEOUT_S, f"MISSION_REQUEST_INT {seq}")
            items.append(MissionItem.of(item))
        self.send(self.mav.mission_ack_encode(tr.sysid, tr.compid, M.MAV_MISSION_ACCEPTED, mission_type))
        return items

    def upload_mission(
        self, items: Sequence[MissionItem], mission_type: int = FENCE, *, timeout_s: float = ANSWER_TIMEOUT_S
    ) -> None:
        """Replace the vehicle's items of ``mission_type`` with ``items`` (none: clear them)."""
        tr = _Transaction(self, mission_type, "fence upload" if mission_type == FENCE else "mission upload")
        tr.send(self.mav.mission_count_encode(tr.sysid, tr.compid, len(items), mission_type))
        stage = "MISSION_COUNT"
        wait_s = timeout_s
        while True:
            msg = tr.expect(
                lambda m: m._type in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"), wait_s, stage
            )
            if msg._type == "MISSION_ACK":
                if msg.type == M.MAV_MISSION_ACCEPTED:
                    return
                if msg.type not in FINAL_LATER:
                    raise tr.refused(msg, stage)
                continue
            seq = int(msg.seq)
            if not 0 <= seq < len(items):
                raise MissionError(f"{self.name}: the vehicle asked for item {seq} of {len(items)}")
            it = items[seq]
            tr.send(
                self.mav.mission_item_int_encode(
                    tr.sysid, tr.compid, seq, it.frame, it.command, 0, 0,
                    it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type,
                )
            )  # fmt: skip
            stage, wait_s = f"item {seq}", ITEM_TIMEOUT_S

    def clear_mission(self, mission_type: int = FENCE, *, timeout_s: float = ANSWER_TIMEOUT_S) -> None:
        """MISSION_CLEAR_ALL of ``mission_type``."""
        tr = _Transaction(self, mission_type, "fence clear" if mission_type == FENCE else "mission clear")
        tr.send(self.mav.mission_clear_all_encode(tr.sysid, tr.compid, mission_type))
        ack = tr.expect(lambda m: m._type == "MISSION_ACK", timeout_s, "MISSION_CLEAR_ALL")
        if ack.type != M.MAV_MISSION_ACCEPTED:
            raise tr.refused(ack, "MISSION_CLEAR_ALL")
