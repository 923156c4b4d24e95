"""Telemetry logs (.tlog) of every MAVLink frame on the game's links, both directions.

The layout MAVProxy, QGroundControl and Mission Planner write and pymavlink reads
(``mavutil.mavlink_connection(PATH)``, ``mavlogdump.py``): records of an 8-byte big-endian timestamp in
microseconds of the Unix epoch followed by exactly one MAVLink frame. One frame per record, not one datagram:
pymavlink's tlog readers take the 8 bytes after each frame as the next timestamp (its mmap reader indexes
the file that way), so a datagram carrying several frames is cut into its frames (:mod:`.wire`), each
written with the datagram's arrival time.

The two low bits of each timestamp carry the link, as MAVProxy writes them (``mavlogdump.py --link N``
selects one): 0 the defender's link received, 1 the intruder's received, 3 sent by us (our own frames and
what a ground station behind ``--gcs`` sent through us). Both vehicles' frames are told apart by their
system ids as well (``--source-system N``).

Cost and safety. A tap (called inside ``VehicleLink.pump`` / ``send``, i.e. on the decision path) only
appends the chunk and its time to a list. :meth:`TlogWriter.flush` cuts, stamps and writes everything
pending with one ``write`` to an unbuffered file; the runner calls it after each tick's setpoints have gone
out and while it waits outside the game, and a tap flushes by itself when what is pending is older than
``max_pending_s``. So a crash loses at most that much, an exception or Ctrl-C nothing (the file is flushed
in ``close()``, which the caller runs in ``finally``).

Time: tlog stamps are the wall clock when a frame arrived or left here. In lockstep the vehicles' clocks do
not follow it; a replay takes time from the messages (``time_boot_ms``), never from these stamps.
"""

from __future__ import annotations

import contextlib
import os
import struct
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.link.wire import FrameSplitter

LINK_DEFENDER_RX = 0
LINK_INTRUDER_RX = 1
LINK_TX = 3  # MAVProxy marks what it sent with 3 too

_STAMP = struct.Struct(">Q")


class TlogError(OSError):
    """The .tlog cannot be created; names the path and why."""


class TlogWriter:
    """Writes a .tlog of one or more links (see the module docstring)."""

    def __init__(
        self, path: str | Path, *, max_pending_s: float = 0.25, log: Callable[[str], None] = print
    ) -> None:
        """Create (truncate) ``path``; nothing is written until frames arrive.

        A write that fails later (disk full) stops the log, says so once through ``log`` and keeps
        :attr:`error`; it never raises into the game.
        """
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "wb", buffering=0)  # noqa: SIM115 - open for the game, closed in close()
        except OSError as exc:
            raise TlogError(f"--tlog {str(path)!r}: cannot create it: {exc.strerror or exc}") from None
        self.log = log
        self.error: str | None = None
        self.max_pending_s = max_pending_s
        self._pending: list[tuple[int, float, bytes, FrameSplitter | None]] = []
        self._oldest_s = 0.0
        self._closed = False
        self.frames = 0
        self.bytes = 0
        self.flushes = 0
        self.flush_ns = 0  # total time spent in flush()

    # ----------------------------------------------------------------- taps
    def attach(self, link: VehicleLink, rx_link_bits: int) -> None:
        """Log everything ``link`` receives (marked ``rx_link_bits``) and sends (marked 3)."""
        link.taps.append(self.tap(rx_link_bits, datagrams=link.transport.datagrams))

    def tap(self, rx_link_bits: int, *, datagrams: bool) -> Callable[[str, bytes, float], None]:
        """A ``VehicleLink.taps`` callable for one link."""
        splitter = FrameSplitter(datagrams=datagrams)

        def _tap(direction: str, data: bytes, now: float) -> None:
            if self._closed:
                return
            if direction == "rx":
                self._pending.append((rx_link_bits, now, data, splitter))
            else:  # our own frames are always whole
                self._pending.append((LINK_TX, now, data, None))
            if len(self._pending) == 1:
                self._oldest_s = now
            elif now - self._oldest_s > self.max_pending_s:
                self.flush()

        return _tap

    # ----------------------------------------------------------------- writing
    def flush(self) -> None:
        """Write everything pending (one write call)."""
        if not self._pending or self._closed:
            return
        t0 = time.perf_counter_ns()
        pending, self._pending = self._pending, []
        out = bytearray()
        pack = _STAMP.pack
        n = 0
        for bits, stamp, data, splitter in pending:
            usec = (int(stamp * 1e6) & ~3) | bits
            head = pack(usec)
            if splitter is None or (splitter.whole(data)):
                frames: Sequence[bytes] = (data,)  # one frame per datagram: the common case
            else:
                frames = splitter.feed(data)
            for frame in frames:
                out += head
                out += frame
                n += 1
        view = memoryview(out)
        try:
            while view:
                written = self._f.write(view)
                if not written:
                    raise OSError(f"write returned {written}")
                view = view[written:]
        except OSError as exc:  # disk full, file system gone: the log stops, the game goes on
            self.error = f"tlog {self.path}: write failed, logging stopped: {exc}"
            self.log(self.error)
            self._closed = True
            with contextlib.suppress(OSError):
                self._f.close()
            return
        self.frames += n
        self.bytes += len(out)
        self.flushes += 1
        self.flush_ns += time.perf_counter_ns() - t0

    def close(self) -> None:
        """Write what is pending and close the file (idempotent)."""
        if self._closed:
            return
        try:
            self.flush()
            if not self._closed:
                os.fsync(self._f.fileno())
        except OSError as exc:
            self.error = self.error or f"tlog {self.path}: {exc}"
        finally:
            self._closed = True
            with contextlib.suppress(OSError):
                self._f.close()

    # ----------------------------------------------------------------- runner attachment
    def fileno(self) -> int | None:
        """Nothing to wait on (the runner's attachment protocol)."""
        return None

    def poll(self) -> None:
        """Nothing to read (the runner's attachment protocol)."""

    def summary(self) -> dict[str, object]:
        """Frames and bytes written, and what writing cost (microseconds), for the result JSON."""
        return {
            "path": str(self.path),
            "error": self.error,
            "frames": self.frames,
            "bytes": self.bytes,
            "flushes": self.flushes,
            "flush_us_mean": self.flush_ns / 1e3 / self.flushes if self.flushes else 0.0,
        }
