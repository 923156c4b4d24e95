"""A faster MAVLink 2 codec with pymavlink's interface: the lockstep loop's hot path.

pymavlink's generated parser is pure Python and general (byte-at-a-time framing, per-call field
reordering): 50-100 us per message here, which made decoding the biggest cost of a lockstep tick. This
module keeps pymavlink's message classes, field values and error reporting, and speeds up the two hot
operations:

- :class:`FastMAVLink` (a ``MAVLink`` subclass): ``parse_buffer`` frames a datagram by its length bytes
  and decodes known, unsigned MAVLink 2 frames with a per-message plan made once (struct, field order,
  arrays, strings), and a whole frame of an id the dialect does not know as pymavlink's ``MAVLink_unknown``
  (with the frame's header, where pymavlink leaves it empty); anything else (MAVLink 1, signed frames, a
  frame cut short, garbage) is handed to pymavlink's own parser from that byte on, so the result is the same
  message for message.
- :func:`pack`: one message to one frame (MAVLink 2, unsigned) with a per-message plan; with signing it is
  pymavlink's ``pack``.
- :class:`FrameEncoder`: the frame of one message type straight from its field values, without a message
  object, for the sends of every lockstep tick (the advance and the position target).
- :func:`resign`: a signed frame with a fresh signature, for a lockstep replay that the receiver's replay
  protection must accept.

The equivalence with pymavlink (same messages, same bytes) is checked by tests/unit/test_mavcodec.py.
"""

from __future__ import annotations

import functools
import hashlib
import struct
from dataclasses import dataclass
from typing import Any

from perimeter_mav.mavwire import mavlink2 as M

__all__ = ["FastMAVLink", "FrameEncoder", "pack", "resign"]

_mcrf4xx = M.mcrf4xx  # fastcrc's C implementation of the X.25 CRC (None if fastcrc is missing)
_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_STX_V2 = M.PROTOCOL_MARKER_V2
_SIGNATURE_LEN = M.MAVLINK_SIGNATURE_BLOCK_LEN  # link id, 6-byte timestamp, 6-byte signature
_LINK_STAMP = struct.Struct("<BQ")


@dataclass(frozen=True, slots=True)
class _Plan:
    cls: Any
    crc_extra: int
    size: int
    unpack: Any  # struct.Struct.unpack of the wire layout
    order: tuple[int, ...] | None  # wire slot of each field in declaration order (None: there are arrays)
    arrays: tuple[tuple[int, int], ...] | None  # per field (declaration order): (first wire slot, length)
    strings: tuple[int, ...]  # fields (declaration order) that are chars (NULs stripped as pymavlink does)


@functools.cache
def _plan(msgid: int) -> _Plan | None:
    """How to decode message ``msgid`` (None: unknown here, pymavlink decides); made once per id."""
    cls = M.mavlink_map.get(msgid)
    plan: _Plan | None = None
    if cls is not None and _mcrf4xx is not None:
        order_map, len_map = cls.orders, cls.lengths  # len_map: per wire field; a char[N] is one slot
        strings = tuple(i for i, t in enumerate(cls.fieldtypes) if t == "char")
        if sum(len_map) == len(len_map):
            plan = _Plan(
                cls, cls.crc_extra, cls.unpacker.size, cls.unpacker.unpack, tuple(order_map), None, strings
            )
        else:
            arrays = tuple((sum(len_map[:o]), len_map[o]) for o in order_map)
            plan = _Plan(cls, cls.crc_extra, cls.unpacker.size, cls.unpacker.unpack, None, arrays, strings)
    return plan


class FastMAVLink(M.MAVLink):  # type: ignore[misc]
    """pymavlink's ``MAVLink`` with a fast path for whole unsigned MAVLink 2 frames (module docstring)."""

    def parse_buffer(self, s: Any) -> list[Any] | None:
        """As pymavlink's: the messages in ``s`` (with ``BAD_DATA`` entries), None if there are none."""
        if self.buf_len() > 0 or self.signing.secret_key is not None or self.callback is not None:
            return super().parse_buffer(s)  # type: ignore[no-any-return]
        data = bytes(s)
        n = len(data)
        out: list[Any] = []
        i = 0
        while i < n:
            if data[i] != _STX_V2 or n - i < 12 or data[i + 2] != 0:
                break  # MAVLink 1, signed or odd flags, garbage, a frame cut short: pymavlink from here
            end = i + data[i + 1] + 12
            if end > n:
                break
            msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
            plan = _plan(msgid)
            if plan is None:
                if msgid in M.mavlink_map or _mcrf4xx is None:
                    break
                out.append(_unknown(data[i:end], msgid))  # pymavlink's (no CRC to check), with its header
                self.total_bytes_received += end - i
                self.total_packets_received += 1
                i = end
                continue
            frame = data[i:end]
            crc = data[end - 2] | (data[end - 1] << 8)
            if _mcrf4xx(frame[1:-2] + bytes((plan.crc_extra,)), 0xFFFF) != crc:
                break  # pymavlink reports it (BAD_DATA with its own reason)
            m = self._decode_fast(plan, frame, msgid, crc)
            if m is None:
                break
            out.append(m)
            self.total_bytes_received += end - i
            self.total_packets_received += 1
            i = end
        if i < n:
            rest = super().parse_buffer(data[i:])
            if rest:
                out.extend(rest)
        return out or None

    @staticmethod
    def _decode_fast(plan: _Plan, frame: bytes, msgid: int, crc: int) -> Any:
        mlen = frame[1]
        payload = frame[10 : 10 + mlen]
        if mlen < plan.size:
            payload = payload + bytes(plan.size - mlen)
        elif mlen > plan.size:
            payload = payload[: plan.size]
        try:
            t = plan.unpack(payload)
        except struct.error:
            return None
        if plan.order is not None:
            fields: list[Any] = [t[o] for o in plan.order]
        else:
            assert plan.arrays is not None
            fields = [t[tip] if L == 1 else list(t[tip : tip + L]) for tip, L in plan.arrays]
        for k in plan.strings:
            v = fields[k]
            if isinstance(v, bytes):
                fields[k] = v.rstrip(b"\x00")
        try:
            m = plan.cls(*fields)
        except Exception:
            return None
        m._signed = False
        m._msgbuf = bytearray(frame)
        m._payload = bytearray(frame[6:-2])  # as pymavlink sets it (from the header's 7th byte on)
        m._crc = crc
        m._header = M.MAVLink_header(msgid, 0, frame[3], mlen, frame[4], frame[5], frame[6])
        return m


def _unknown(frame: bytes, msgid: int) -> Any:
    """The ``MAVLink_unknown`` pymavlink makes of a frame whose id its dialect lacks, with the frame's header.

    pymavlink leaves that message's header empty (id -2, system 0); here it is the frame's, so the vehicle's
    messages of ids the dialect does not know are still the vehicle's (its stream census).
    """
    m = M.MAVLink_unknown(msgid, bytearray(frame))
    m._header = M.MAVLink_header(msgid, 0, frame[3], frame[1], frame[4], frame[5], frame[6])
    return m


def _payload_only(mav: Any, crc_extra: int, payload: bytes, force_mavlink1: bool = False) -> bytes:
    return payload


def _unsigned_fast(mav: Any) -> bool:
    """Whether frames for ``mav`` are made here (unsigned, the C CRC present) rather than by pymavlink."""
    return _mcrf4xx is not None and not mav.signing.sign_outgoing


def _framed(payload: bytes, mav: Any, id_lo: int, id_hi: int, crc_extra: bytes) -> tuple[bytes, bytes, int]:
    """An unsigned MAVLink 2 frame numbered ``mav.seq`` around ``payload``: (frame, truncated payload, CRC)."""
    body = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 truncates trailing zeros (keeps one byte)
    header = _HEADER_V2.pack(_STX_V2, len(body), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, id_lo, id_hi)
    crc = _mcrf4xx(header[1:] + body + crc_extra, 0xFFFF)
    return header + body + _CRC.pack(crc), body, crc


def pack(msg: Any, mav: Any) -> bytes:
    """``msg.pack(mav)``: the same frame, and the same ``_header`` / ``_payload`` / ``_msgbuf`` / ``_crc``.

    The caller advances ``mav.seq``. Fast for unsigned MAVLink 2; signed frames are pymavlink's.

    The generated ``pack`` of each message class lays out its payload (fast: one ``struct`` call) and hands
    it to the generic ``_pack``, which is slow (byte loops, a header ``struct.pack`` with a format string
    each time). Here an instance attribute shadows ``_pack`` for the one call, so the payload comes back,
    and the frame is made from it with precompiled structs and the C CRC.
    """
    if not _unsigned_fast(mav):
        return bytes(msg.pack(mav))
    msg._pack = _payload_only
    try:
        payload = msg.pack(mav)
    finally:
        del msg._pack
    msgid = msg._header.msgId
    frame, body, crc = _framed(payload, mav, msgid & 0xFFFF, msgid >> 16, bytes((msg.crc_extra,)))
    msg._payload = body
    msg._header = M.MAVLink_header(msgid, 0, 0, len(body), mav.seq, mav.srcSystem, mav.srcComponent)
    msg._msgbuf = bytearray(frame)
    msg._crc = crc
    return frame


class FrameEncoder:
    """Frames of one message type (numbers only) from its field values in wire order, without a message.

    The same bytes as ``pack(cls(*fields), mav)`` (tests/unit/test_mavcodec.py) at a third of its cost:
    pymavlink's message object, its header object and two buffer copies are skipped. Unsigned MAVLink 2
    only: where :meth:`usable` is False (signing on), build the message and use :func:`pack`. The caller
    advances ``mav.seq``. ``wire`` is the field order on the wire (pymavlink's ``ordered_fieldnames``:
    largest types first), not the declaration order of the ``*_encode`` functions.
    """

    __slots__ = ("_crc_extra", "_id_hi", "_id_lo", "_order", "_pack", "cls", "wire")

    def __init__(self, cls: Any) -> None:
        if sum(cls.lengths) != len(cls.lengths) or "char" in cls.fieldtypes:
            raise ValueError(f"{cls.msgname}: array and string fields are not supported by FrameEncoder")
        self.cls = cls
        self.wire: tuple[str, ...] = tuple(cls.ordered_fieldnames)
        self._order = tuple(cls.orders)  # wire slot of each field in declaration order
        self._pack = cls.unpacker.pack
        self._crc_extra = bytes((cls.crc_extra,))
        self._id_lo, self._id_hi = cls.id & 0xFFFF, cls.id >> 16

    usable = staticmethod(_unsigned_fast)  # whether frames for a ``mav`` can be made here

    def frame(self, mav: Any, *wire_values: Any) -> bytes:
        """The frame of the message with these field values (wire order), numbered ``mav.seq``."""
        return _framed(self._pack(*wire_values), mav, self._id_lo, self._id_hi, self._crc_extra)[0]

    def message(self, wire_values: tuple[Any, ...]) -> Any:
        """The pymavlink message with these field values (wire order): for a resend, or a signed link."""
        return self.cls(*[wire_values[o] for o in self._order])


def resign(frame: bytes, signing: Any) -> bytes:
    """``frame`` (signed MAVLink 2) with a new signature from ``signing``: its link id and next timestamp.

    A MAVLink 2 receiver drops a signed frame whose timestamp is not newer than the last one of its stream
    (replay protection), so frames sent again as they were never arrive. Sequence number, payload and CRC
    stay: a receiver that drops repeated sequence numbers still recognises the repeat. The signature is
    pymavlink's (``MAVLink_message.sign_packet``): SHA-256 over the key, the frame and the link id and
    timestamp, first 6 bytes. ``signing.timestamp`` moves on by one. A frame that is not signed is returned
    as it is.
    """
    if len(frame) < 12 + _SIGNATURE_LEN or frame[0] != _STX_V2 or not frame[2] & M.MAVLINK_IFLAG_SIGNED:
        return frame
    unsigned_part = frame[:-_SIGNATURE_LEN] + _LINK_STAMP.pack(signing.link_id, signing.timestamp)[:7]
    signing.timestamp += 1
    return unsigned_part + hashlib.sha256(signing.secret_key + unsigned_part).digest()[:6]
