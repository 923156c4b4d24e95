"""A game's telemetry budget from its .tlog: per vehicle and direction, each message's rate and bytes/s on the wire.

    python tools/link_budget.py GAME.tlog [--since-streams-trimmed] [--markdown]

Bytes are whole MAVLink frames as they went over the link (header, payload as sent -- MAVLink 2 trims
trailing zeros --, checksum, signature if any), what a radio carries before its own framing. The window is
the whole log, or with ``--since-streams-trimmed`` from the runner's last SET_MESSAGE_INTERVAL (the
vehicles ready and their streams trimmed: what flies during take-off, start and game) to the last frame.
Frames the runner sent are the uplink of the vehicle they target; an untargeted one (our heartbeat,
TIMESYNC) is sent on every link and counts for each vehicle once.
"""

from __future__ import annotations

import argparse
import collections
import struct
import sys
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as M

_STAMP = struct.Struct(">Q")
LINK_NAMES = {0: "defender", 1: "intruder"}
SET_MESSAGE_INTERVAL = 511


def read_tlog(path: Path) -> list[tuple[float, int, bytes]]:
    """(time s, link bits, frame) of every record (one frame each)."""
    data = path.read_bytes()
    out: list[tuple[float, int, bytes]] = []
    i = 0
    while i + 11 < len(data):
        usec = _STAMP.unpack_from(data, i)[0]
        j = i + 8
        if data[j] == 0xFD:
            size = data[j + 1] + 12 + (13 if data[j + 2] & 1 else 0)
        elif data[j] == 0xFE:
            size = data[j + 1] + 8
        else:
            raise ValueError(f"{path}: no MAVLink frame at byte {j}")
        out.append((usec / 1e6, usec & 3, data[j : j + size]))
        i = j + size
    return out


def _msg_id(frame: bytes) -> int:
    if frame[0] == 0xFD:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5]


def _target(mav: M.MAVLink, frame: bytes) -> tuple[int | None, int | None]:
    """(target_system, command) of a frame we sent (None where it has none)."""
    try:
        msgs = mav.parse_buffer(frame) or []
    except Exception:
        return None, None
    for m in msgs:
        return getattr(m, "target_system", None), getattr(m, "command", None)
    return None, None


def budget(path: Path, *, since_trim: bool) -> tuple[float, dict[tuple[str, str, str], tuple[float, float]]]:
    """The window's length (s) and (vehicle, direction, message) -> (frames, bytes)."""
    records = read_tlog(path)
    mav = M.MAVLink(None)
    mav.robust_parsing = True
    sysids: dict[int, str] = {}
    for _, bits, frame in records:
        if bits in LINK_NAMES and len(frame) > 6:
            sysids.setdefault(frame[5] if frame[0] == 0xFD else frame[3], LINK_NAMES[bits])
    start = records[0][0]
    targets = []
    for t, bits, frame in records:
        tgt = _target(mav, frame) if bits == 3 else (None, None)
        targets.append(tgt)
        if since_trim and bits == 3 and tgt[1] == SET_MESSAGE_INTERVAL:
            start = t
    counts: dict[tuple[str, str, str], list[float]] = collections.defaultdict(lambda: [0.0, 0.0])
    for (t, bits, frame), (tgt, _) in zip(records, targets, strict=True):
        if t < start:
            continue
        mid = _msg_id(frame)
        name = M.mavlink_map[mid].msgname if mid in M.mavlink_map else f"id {mid}"
        if bits in LINK_NAMES:
            shares, way = {LINK_NAMES[bits]: 1.0}, "down"
        elif tgt in sysids:
            shares, way = {sysids[tgt]: 1.0}, "up"
        else:  # sent on every link: each record is one link's copy
            shares, way = {v: 1.0 / len(LINK_NAMES) for v in LINK_NAMES.values()}, "up"
        for v, share in shares.items():
            c = counts[(v, way, name)]
            c[0] += share
            c[1] += share * len(frame)
    window = records[-1][0] - start
    return window, {k: (c[0], c[1]) for k, c in counts.items()}


def main(argv: list[str] | None = None) -> int:
    """Print the table."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("tlog", type=Path)
    p.add_argument("--since-streams-trimmed", action="store_true")
    args = p.parse_args(argv)
    if not args.tlog.is_file():
        p.error(f"{args.tlog}: no such file")
    window, counts = budget(args.tlog, since_trim=args.since_streams_trimmed)
    print(f"window {window:.1f} s")
    print("| vehicle | direction | message | rate (Hz) | bytes/frame | bytes/s |")
    print("|---|---|---|---:|---:|---:|")
    totals: dict[tuple[str, str], float] = collections.defaultdict(float)
    for (v, way, name), (n, b) in sorted(counts.items(), key=lambda kv: (kv[0][0], kv[0][1], -kv[1][1])):
        totals[(v, way)] += b / window
        print(f"| {v} | {way} | {name} | {n / window:.1f} | {b / n:.0f} | {b / window:.0f} |")
    for (v, way), bps in sorted(totals.items()):
        print(f"| {v} | {way} | **total** | | | **{bps:.0f}** |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
