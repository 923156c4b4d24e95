"""MAVLink frames as bytes (perimeter_mav.link.wire) and the .tlog writer, read back by pymavlink itself."""

from __future__ import annotations

import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink import mavutil

from perimeter_mav.link import wire
from perimeter_mav.link.tlog import LINK_DEFENDER_RX, LINK_INTRUDER_RX, LINK_TX, TlogError, TlogWriter
from perimeter_mav.mavwire import mavlink2 as M

MAVLOGDUMP = Path(sys.executable).parent / "mavlogdump.py"


def codec(sysid: int, compid: int = 1) -> M.MAVLink:
    return M.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def pack(mav: M.MAVLink, msg) -> bytes:
    buf = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return buf


def test_targets_read_from_the_payload_without_decoding():
    mav = codec(255, 190)
    ack = pack(mav, M.MAVLink_command_ack_message(400, 0, 0, 0, 255, 230))
    assert wire.target(ack) == (255, 230)
    sp = pack(mav, mav.set_position_target_local_ned_encode(5, 2, 1, 1, 0, *[0.0] * 11))
    assert wire.target(sp) == (2, 1)
    cmd = pack(mav, mav.command_long_encode(1, 0, 176, 0, 1, 5, 0, 0, 0, 0, 0))
    assert wire.target(cmd) == (1, 0)
    assert wire.target(pack(mav, mav.heartbeat_encode(6, 8, 0, 0, 4))) == (0, 0)  # no target: broadcast
    # MAVLink 2 drops trailing zeros: an ACK without target extension is broadcast
    assert wire.target(pack(mav, M.MAVLink_command_ack_message(400, 0, 0, 0, 0, 0))) == (0, 0)
    h = wire.header(sp)
    assert (h.version, h.sysid, h.compid, h.msgid) == (
        2,
        255,
        190,
        M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
    )


def test_mavlink1_and_signed_frames_have_their_own_lengths():
    v1 = M.MAVLink(None, srcSystem=3, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    frame = bytes(M.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(v1, force_mavlink1=True))
    assert frame[0] == wire.MAGIC_V1 and wire.frame_length(frame) == len(frame)
    assert wire.header(frame).sysid == 3
    signed = codec(1)
    signed.signing.secret_key = bytes(32)
    signed.signing.sign_outgoing = True
    sframe = pack(signed, signed.heartbeat_encode(2, 3, 0, 0, 4))
    assert wire.frame_length(sframe) == len(sframe) == 12 + 9 + 13


def frames_of_many() -> list[bytes]:
    mav = codec(1)
    out = [pack(mav, mav.heartbeat_encode(2, 3, 0, 0, 4))]
    out += [pack(mav, mav.local_position_ned_encode(10 * i, i, 0, 0, 0, 0, 0)) for i in range(3)]
    out.append(pack(mav, mav.statustext_encode(6, b"hello")))
    return out


def test_splitter_cuts_datagrams_and_streams():
    frames = frames_of_many()
    blob = b"".join(frames)
    dg = wire.FrameSplitter(datagrams=True)
    assert dg.feed(blob) == frames
    assert dg.feed(b"\x00junk" + frames[0]) == [frames[0]] and dg.skipped_bytes == 5
    assert dg.feed(frames[1][:-3]) == [] and dg.truncated == 1  # a datagram ending inside a frame
    assert dg.feed(frames[2]) == [frames[2]]  # ...never swallows the next one
    stream = wire.FrameSplitter(datagrams=False)
    got = []
    for i in range(0, len(blob), 7):  # TCP: frames straddle chunks
        got += stream.feed(blob[i : i + 7])
    assert got == frames


@given(st.binary(max_size=300))
def test_splitter_never_fails_on_garbage(data):
    wire.FrameSplitter(datagrams=True).feed(data)
    wire.FrameSplitter(datagrams=False).feed(data)


def read_tlog(path: Path) -> list:
    log = mavutil.mavlink_connection(str(path))  # .tlog: pymavlink's mmap reader
    out = []
    while (m := log.recv_match()) is not None:
        out.append(m)
    return out


def test_tlog_has_one_frame_per_record_and_both_systems(tmp_path):
    """A datagram of several frames becomes several records; pymavlink reads every one back."""
    path = tmp_path / "game.tlog"
    w = TlogWriter(path)
    d_tap = w.tap(LINK_DEFENDER_RX, datagrams=True)
    a_tap = w.tap(LINK_INTRUDER_RX, datagrams=True)
    t0 = time.time()
    d_frames = frames_of_many()
    a_mav = codec(2)
    a_frames = [pack(a_mav, a_mav.local_position_ned_encode(10 * i, -i, 0, 0, 0, 0, 0)) for i in range(4)]
    gcs = codec(255, 190)
    tx = pack(gcs, gcs.set_position_target_local_ned_encode(7, 1, 1, 1, 0, *[0.0] * 11))
    d_tap("rx", b"".join(d_frames), t0)  # one datagram, five frames
    a_tap("rx", b"".join(a_frames[:2]), t0 + 0.01)
    d_tap("tx", tx, t0 + 0.02)
    a_tap("rx", b"".join(a_frames[2:]), t0 + 0.03)
    w.close()
    msgs = read_tlog(path)
    assert [m.get_type() for m in msgs].count("BAD_DATA") == 0
    assert len(msgs) == len(d_frames) + len(a_frames) + 1
    by_sys = {s: [m for m in msgs if m.get_srcSystem() == s] for s in (1, 2, 255)}
    assert [m.get_msgbuf() for m in by_sys[1]] == d_frames
    assert [bytes(m.get_msgbuf()) for m in by_sys[2]] == a_frames
    assert by_sys[255][0].get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert {m._link for m in by_sys[1]} == {LINK_DEFENDER_RX}
    assert {m._link for m in by_sys[2]} == {LINK_INTRUDER_RX}
    assert by_sys[255][0]._link == LINK_TX
    assert by_sys[2][-1]._timestamp == pytest.approx(t0 + 0.03, abs=1e-5)
    raw = path.read_bytes()
    (usec,) = struct.unpack(">Q", raw[:8])
    assert usec == (int(t0 * 1e6) & ~3) | LINK_DEFENDER_RX  # big-endian microseconds, link in the low bits
    assert raw[8] == wire.MAGIC_V2


def test_mavlogdump_reads_it_and_filters_by_system(tmp_path):
    path = tmp_path / "game.tlog"
    w = TlogWriter(path)
    tap = w.tap(LINK_DEFENDER_RX, datagrams=True)
    a = w.tap(LINK_INTRUDER_RX, datagrams=True)
    tap("rx", b"".join(frames_of_many()), time.time())
    a_mav = codec(2)
    a("rx", pack(a_mav, a_mav.local_position_ned_encode(99, 7.5, 0, 0, 0, 0, 0)), time.time())
    w.close()
    out = subprocess.run(
        [sys.executable, str(MAVLOGDUMP), "--types", "LOCAL_POSITION_NED", "--source-system", "2", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    lines = [ln for ln in out.splitlines() if "LOCAL_POSITION_NED" in ln]
    assert len(lines) == 1 and "x : 7.5" in lines[0], out


def test_pending_frames_are_flushed_by_age_and_on_close(tmp_path):
    path = tmp_path / "a.tlog"
    w = TlogWriter(path, max_pending_s=0.05)
    tap = w.tap(LINK_DEFENDER_RX, datagrams=True)
    f = frames_of_many()
    t = time.time()
    tap("rx", f[0], t)
    assert path.stat().st_size == 0  # pending: the runner flushes after its tick
    tap("rx", f[1], t + 0.1)  # older than max_pending_s: written by the tap itself
    assert path.stat().st_size == 2 * 8 + len(f[0]) + len(f[1])
    tap("rx", f[2], t + 0.11)
    w.close()
    assert len(read_tlog(path)) == 3
    tap("rx", f[3], t + 0.2)  # after close: ignored, no error
    w.close()


def test_uncreatable_tlog_is_a_typed_error(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(TlogError, match="cannot create"):
        TlogWriter(tmp_path / "file" / "sub.tlog")
