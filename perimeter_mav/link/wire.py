"""MAVLink frames as bytes: splitting a chunk into frames, and reading a frame's addresses without decoding it.

What a .tlog writer and a router need, and nothing more: the header says how long a frame is (MAVLink 1:
magic 0xFE, 6-byte header; MAVLink 2: magic 0xFD, 10-byte header, 13 more bytes when signed) and who sent it;
the payload holds ``target_system`` / ``target_component`` at an offset fixed per message id. The offsets
come from pymavlink's generated dialect (the messages' wire order and struct format), the way
mavlink-router reads them from the generated C headers, so a frame is routed without decoding it (a few
microseconds instead of ~12 us). CRCs are not checked here: the receiving parser does that.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass

from perimeter_mav.mavwire import mavlink2 as M

MAGIC_V1 = M.PROTOCOL_MARKER_V1  # 0xFE
MAGIC_V2 = M.PROTOCOL_MARKER_V2  # 0xFD
_HEADER_V1 = 6
_HEADER_V2 = 10
_CRC = 2
_SIGNATURE = M.MAVLINK_SIGNATURE_BLOCK_LEN  # 13


def _target_offsets() -> dict[int, tuple[int | None, int | None]]:
    """Per message id: byte offsets of ``target_system`` and ``target_component`` in the payload."""
    out: dict[int, tuple[int | None, int | None]] = {}
    for msgid, cls in M.mavlink_map.items():
        names = list(cls.ordered_fieldnames)
        if "target_system" not in names:
            continue
        tokens = re.findall(r"(\d*)([a-zA-Z?])", cls.unpacker.format.lstrip("<>=!@"))
        if len(tokens) != len(names):
            continue  # a layout this reader does not understand: treated as untargeted
        offsets: dict[str, int] = {}
        at = 0
        for name, (count, code) in zip(names, tokens, strict=True):
            offsets[name] = at
            at += struct.calcsize(f"<{count}{code}")
        out[msgid] = (offsets.get("target_system"), offsets.get("target_component"))
    return out


TARGET_OFFSETS = _target_offsets()


@dataclass(frozen=True, slots=True)
class FrameHeader:
    """What a frame's header says (``seq`` 0..255, ``msgid`` 24 bits in MAVLink 2)."""

    version: int  # 1 or 2
    seq: int
    sysid: int
    compid: int
    msgid: int
    payload_offset: int
    payload_len: int


def frame_length(buf: bytes | bytearray | memoryview, at: int = 0) -> int | None:
    """Length of the frame starting at ``buf[at]`` (a magic byte), or None if its header is not all there."""
    magic = buf[at]
    if magic == MAGIC_V2:
        if len(buf) - at < 3:
            return None
        signed = buf[at + 2] & M.MAVLINK_IFLAG_SIGNED
        return _HEADER_V2 + buf[at + 1] + _CRC + (_SIGNATURE if signed else 0)
    if magic == MAGIC_V1:
        if len(buf) - at < 2:
            return None
        return _HEADER_V1 + buf[at + 1] + _CRC
    raise ValueError(f"no MAVLink magic byte at offset {at}")


def header(frame: bytes) -> FrameHeader:
    """The header of one whole frame."""
    if frame[0] == MAGIC_V2:
        msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        return FrameHeader(2, frame[4], frame[5], frame[6], msgid, _HEADER_V2, frame[1])
    if frame[0] == MAGIC_V1:
        return FrameHeader(1, frame[2], frame[3], frame[4], frame[5], _HEADER_V1, frame[1])
    raise ValueError("not a MAVLink frame")


def target(frame: bytes) -> tuple[int, int]:
    """``(target_system, target_component)`` of a frame; ``(0, 0)`` (broadcast) when it has none.

    MAVLink 2 drops trailing zero bytes of a payload, so a target past the payload's end is 0.
    """
    if frame[0] == MAGIC_V2:
        msgid, base = frame[7] | (frame[8] << 8) | (frame[9] << 16), _HEADER_V2
    elif frame[0] == MAGIC_V1:
        msgid, base = frame[5], _HEADER_V1
    else:
        raise ValueError("not a MAVLink frame")
    offs = TARGET_OFFSETS.get(msgid)
    if offs is None:
        return (0, 0)
    end = base + frame[1]
    sys_off, comp_off = offs
    ts = frame[base + sys_off] if sys_off is not None and base + sys_off < end else 0
    tc = frame[base + comp_off] if comp_off is not None and base + comp_off < end else 0
    return ts, tc


class FrameSplitter:
    """Cuts received chunks into whole MAVLink frames.

    ``datagrams=True`` (UDP): every chunk is a whole datagram, so a frame that does not end inside it is
    dropped (and counted) rather than joined with the next datagram. Otherwise (TCP, serial) the tail of a
    chunk waits for the next one. Bytes that are not part of a frame (before a magic byte) are skipped.
    """

    def __init__(self, *, datagrams: bool) -> None:
        self.datagrams = datagrams
        self._rest = b""
        self.skipped_bytes = 0
        self.truncated = 0

    def whole(self, chunk: bytes) -> bool:
        """Whether ``chunk`` is exactly one frame and nothing is left over from a previous chunk."""
        if self._rest or len(chunk) < 3 or chunk[0] not in (MAGIC_V2, MAGIC_V1):
            return False
        return frame_length(chunk) == len(chunk)

    def feed(self, chunk: bytes) -> list[bytes]:
        """The whole frames in ``chunk`` (after what was left of the previous one)."""
        buf = self._rest + chunk if self._rest else chunk
        self._rest = b""
        frames: list[bytes] = []
        i, n = 0, len(buf)
        while i < n:
            b = buf[i]
            if b != MAGIC_V2 and b != MAGIC_V1:
                nxt = _next_magic(buf, i + 1)
                self.skipped_bytes += nxt - i
                i = nxt
                continue
            length = frame_length(buf, i)
            if length is None or i + length > n:
                if self.datagrams:
                    self.truncated += 1
                else:
                    self._rest = bytes(buf[i:])
                break
            frames.append(bytes(buf[i : i + length]))
            i += length
        return frames


def _next_magic(buf: bytes, start: int) -> int:
    a, b = buf.find(MAGIC_V2, start), buf.find(MAGIC_V1, start)
    if a < 0:
        return b if b >= 0 else len(buf)
    return a if b < 0 else min(a, b)
