"""perimeter_mav.mavcodec against pymavlink itself: the same frames out, the same messages in.

Every message class of the dialect, with random field values, is packed by both (same bytes, same header
fields on the message) and parsed back by both (same message, field for field, and the same header); and
datagrams of several frames with garbage, cut frames and bad CRCs in between give the same list of
messages and BAD_DATA entries from both parsers. FrameEncoder (a frame from field values, no message
object) gives pymavlink's frame for every message class without arrays or strings; resign gives a signed
frame the signature pymavlink would give it at the next timestamp.
"""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perimeter_mav.mavcodec import FastMAVLink, FrameEncoder, pack, resign
from perimeter_mav.mavwire import mavlink2 as M

CLASSES = sorted(M.mavlink_map.values(), key=lambda c: c.id)

_INT_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1),
    "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
}


def _scalar(ftype: str) -> st.SearchStrategy[object]:
    if ftype in _INT_RANGES:
        lo, hi = _INT_RANGES[ftype]
        return st.one_of(st.just(0), st.integers(lo, hi))
    if ftype == "float":
        return st.one_of(st.just(0.0), st.floats(width=32, allow_nan=True, allow_infinity=True))
    if ftype == "double":
        return st.one_of(st.just(0.0), st.floats(allow_nan=True, allow_infinity=True))
    raise AssertionError(ftype)


def _fields(cls: type) -> st.SearchStrategy[list[object]]:
    parts = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if ftype == "char":
            size = max(n, 1)
            parts.append(st.binary(max_size=size).map(lambda b: b.replace(b"\x00", b"a")))
        elif n:
            parts.append(st.lists(_scalar(ftype), min_size=n, max_size=n))
        else:
            parts.append(_scalar(ftype))
    return st.tuples(*parts).map(list)


@st.composite
def messages(draw: st.DrawFn) -> object:
    cls = draw(st.sampled_from(CLASSES))
    return cls(*draw(_fields(cls)))


def _same(a: object, b: object) -> None:
    assert type(a) is type(b)
    assert str(a) == str(b)  # every field (NaN prints alike)
    ha, hb = a.get_header(), b.get_header()
    if a.get_type().startswith("UNKNOWN_") and vars(ha) != vars(hb):  # the fast path's: the frame's header
        frame = a.get_msgbuf()
        assert (ha.msgId, ha.seq, ha.srcSystem, ha.srcComponent) == (int(a.get_type()[8:]), *frame[4:7])
    else:
        assert vars(ha) == vars(hb)
    assert a.get_msgbuf() == b.get_msgbuf() and a.get_crc() == b.get_crc()
    if a.get_type() != "BAD_DATA":
        assert a.get_payload() == b.get_payload()


def _codec(seq: int = 0) -> M.MAVLink:
    mav = M.MAVLink(None, srcSystem=7, srcComponent=1)
    mav.seq = seq
    return mav


@settings(max_examples=250, deadline=None)
@given(msg=messages(), seq=st.integers(0, 255))
def test_pack_gives_pymavlinks_frame(msg: object, seq: int) -> None:
    try:
        theirs = bytes(msg.pack(_codec(seq)))
    except (struct.error, OverflowError):
        with pytest.raises((struct.error, OverflowError)):
            pack(msg, _codec(seq))
        return
    header_theirs = vars(msg.get_header()).copy()
    ours = pack(msg, _codec(seq))
    assert ours == theirs
    assert vars(msg.get_header()) == header_theirs and bytes(msg.get_msgbuf()) == theirs


@settings(max_examples=250, deadline=None)
@given(msg=messages(), seq=st.integers(0, 255))
def test_frame_encoder_gives_pymavlinks_frame(msg: object, seq: int) -> None:
    cls = type(msg)
    if sum(cls.lengths) != len(cls.lengths) or "char" in cls.fieldtypes:
        with pytest.raises(ValueError, match="array and string fields"):
            FrameEncoder(cls)
        return
    enc = FrameEncoder(cls)
    wire = tuple(getattr(msg, name) for name in enc.wire)
    try:
        theirs = bytes(msg.pack(_codec(seq)))
    except (struct.error, OverflowError):
        with pytest.raises((struct.error, OverflowError)):
            enc.frame(_codec(seq), *wire)
        return
    assert enc.usable(_codec(seq))
    assert enc.frame(_codec(seq), *wire) == theirs
    assert bytes(enc.message(wire).pack(_codec(seq))) == theirs  # and back to the same message


def test_frame_encoder_is_not_for_a_signed_link() -> None:
    tx = _codec()
    tx.signing.secret_key, tx.signing.sign_outgoing = bytes(range(32)), True
    assert not FrameEncoder.usable(tx)


@settings(max_examples=250, deadline=None)
@given(msg=messages(), seq=st.integers(0, 255))
def test_parse_gives_pymavlinks_message(msg: object, seq: int) -> None:
    try:
        frame = bytes(msg.pack(_codec(seq)))
    except (struct.error, OverflowError):
        return
    ours, theirs = FastMAVLink(None), M.MAVLink(None)
    a, b = ours.parse_buffer(frame), theirs.parse_buffer(frame)
    assert a is not None and b is not None and len(a) == len(b) == 1
    _same(a[0], b[0])
    assert ours.total_packets_received == theirs.total_packets_received
    assert ours.total_bytes_received == theirs.total_bytes_received


@st.composite
def datagrams(draw: st.DrawFn) -> bytes:
    """Frames of random messages, some damaged, with garbage between: one datagram."""
    out = b""
    for _ in range(draw(st.integers(0, 6))):
        msg = draw(messages())
        try:
            frame = bytearray(msg.pack(_codec(draw(st.integers(0, 255)))))
        except (struct.error, OverflowError):
            continue
        damage = draw(st.sampled_from(["none", "none", "crc", "cut", "flags", "garbage"]))
        if damage == "crc":
            frame[-1] ^= 0x5A
        elif damage == "cut":
            frame = frame[: draw(st.integers(1, len(frame) - 1))]
        elif damage == "flags":
            frame[2] = draw(st.integers(1, 255))
        elif damage == "garbage":
            frame = bytearray(draw(st.binary(min_size=1, max_size=20))) + frame
        out += bytes(frame)
    return out


@settings(max_examples=250, deadline=None)
@given(data=datagrams())
def test_datagrams_parse_as_pymavlink_parses_them(data: bytes) -> None:
    ours, theirs = FastMAVLink(None), M.MAVLink(None)
    ours.robust_parsing = theirs.robust_parsing = True
    a, b = ours.parse_buffer(data) or [], theirs.parse_buffer(data) or []
    assert [m.get_type() for m in a] == [m.get_type() for m in b]
    for x, y in zip(a, b, strict=True):
        _same(x, y)
    assert ours.buf_len() == theirs.buf_len()  # what is left of a frame cut short
    assert ours.total_receive_errors == theirs.total_receive_errors


def test_an_unknown_id_is_pymavlinks_unknown_message_with_its_header_and_the_rest_is_decoded() -> None:
    # PX4 pushes ids the dialect lacks: each is skipped by its length, the frames after it stay on the fast path
    unknown_id = 60001
    assert unknown_id not in M.mavlink_map
    body = bytes(range(1, 9))
    head = bytes(
        (0xFD, len(body), 0, 0, 42, 3, 1, unknown_id & 0xFF, (unknown_id >> 8) & 0xFF, unknown_id >> 16)
    )
    odd = head + body + b"\x12\x34"
    known = bytes(_codec(5).heartbeat_encode(2, 12, 0, 0, 4).pack(_codec(5)))
    ours, theirs = FastMAVLink(None), M.MAVLink(None)
    a, b = ours.parse_buffer(odd + known), theirs.parse_buffer(odd + known)
    assert a is not None and b is not None
    assert [m.get_type() for m in a] == [m.get_type() for m in b] == [f"UNKNOWN_{unknown_id}", "HEARTBEAT"]
    assert a[0].data == b[0].data and a[0].get_msgbuf() == b[0].get_msgbuf() == bytearray(odd)
    h = a[0].get_header()
    assert (h.msgId, h.seq, h.srcSystem, h.srcComponent) == (unknown_id, 42, 3, 1)
    _same(a[1], b[1])
    assert ours.total_packets_received == theirs.total_packets_received == 2


def test_a_signed_link_is_pymavlinks_own_path() -> None:
    key = bytes(range(32))
    tx = _codec()
    tx.signing.secret_key, tx.signing.sign_outgoing, tx.signing.timestamp = key, True, 1
    msg = M.MAVLink_heartbeat_message(2, 3, 81, 4, 4, 3)
    frame = pack(msg, tx)
    assert frame[2] & M.MAVLINK_IFLAG_SIGNED and len(frame) == 12 + frame[1] + 13
    rx = FastMAVLink(None)
    rx.signing.secret_key = key
    (got,) = rx.parse_buffer(frame)
    assert got.get_type() == "HEARTBEAT" and got.get_signed()


def _signing_codec(timestamp: int) -> M.MAVLink:
    mav = _codec(seq=9)
    mav.signing.secret_key, mav.signing.sign_outgoing = bytes(range(32)), True
    mav.signing.timestamp, mav.signing.link_id = timestamp, 3
    return mav


def test_resign_is_pymavlinks_signature_at_the_next_timestamp_and_passes_replay_protection() -> None:
    msg = M.MAVLink_command_ack_message(31010, 0, 4, 1250, 255, 190)
    tx = _signing_codec(1000)
    frame = pack(msg, tx)
    rx = FastMAVLink(None)
    rx.signing.secret_key = bytes(range(32))
    rx.robust_parsing = True
    assert rx.parse_buffer(frame)[0].get_type() == "COMMAND_ACK"
    assert rx.parse_buffer(frame)[0].get_type() == "BAD_DATA"  # the same frame again: a replay, dropped
    again = resign(frame, tx.signing)
    assert tx.signing.timestamp == 1002
    assert again == pack(M.MAVLink_command_ack_message(31010, 0, 4, 1250, 255, 190), _signing_codec(1001))
    assert again[:-13] == frame[:-13]  # same sequence number, payload and CRC
    (got,) = rx.parse_buffer(again)
    assert got.get_type() == "COMMAND_ACK" and got.get_signed() and got.get_seq() == 9
    unsigned = pack(msg, _codec())
    assert resign(unsigned, tx.signing) == unsigned and tx.signing.timestamp == 1002
