"""Stopping everything: Ctrl-C / SIGTERM, the abort action on every vehicle; a second Ctrl-C lands them all.

Ctrl-C or SIGTERM ends a run and puts every vehicle into the abort action; a second Ctrl-C within 3 s lands
every vehicle at once.

:class:`AbortSignals` holds SIGINT and SIGTERM for the length of a run. The first of either raises
``KeyboardInterrupt`` where the run is (the game ends, ``terminal_event`` ``interrupted``); the run then
stops every vehicle with ``--on-abort`` (:func:`stop_all`: ``hold`` its hold mode, ``land`` its land mode
where it is, ``rtl`` home), no setpoint from the runner after that. While it does, a second Ctrl-C within
``SECOND_PRESS_S`` of the one before raises :class:`LandAllNow`: :func:`land_all_now` sends every vehicle
its land mode at once (the commands all out before any answer is waited for), and nothing else. A later
press only restarts that window; it never interrupts the stopping half-way.

The vehicles stopped are any list of sessions: one game's two, a team's N + M. A vehicle the runner leaves to
its autopilot (a fence breach) is not among them.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Sequence
from types import FrameType, TracebackType
from typing import Literal

from perimeter_mav.link.errors import LinkError
from perimeter_mav.mavwire import mavlink2 as M
from perimeter_mav.runner.session import VehicleSession, hold_all
from perimeter_mav.runner.ticker import Ticker

AbortAction = Literal["hold", "land", "rtl"]
ABORT_CHOICES: tuple[str, ...] = ("hold", "land", "rtl")
SECOND_PRESS_S = 3.0  # a second Ctrl-C within this lands every vehicle at once
LAND_ACK_WAIT_S = 1.0  # land_all_now: how long the answers are waited for, the commands sent again
MODE_WAIT_S = 3.0  # stop_all: how long a vehicle may take to show the abort mode


class LandAllNow(KeyboardInterrupt):
    """A second Ctrl-C within SECOND_PRESS_S: land every vehicle at once."""


class AbortSignals:
    """SIGINT / SIGTERM during a run (module docstring); a context manager, effective in the main thread."""

    def __init__(self, log: Callable[[str], None] = print) -> None:
        self.log = log
        self.aborting = False
        self.last_press_s = -float("inf")
        self.signal_name: str | None = None  # what started the abort: "SIGINT" (Ctrl-C), "SIGTERM"
        self._old: dict[int, object] = {}

    def __enter__(self) -> AbortSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._on_signal)
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)  # type: ignore[arg-type]
        self._old.clear()

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        now = time.monotonic()
        if not self.aborting:
            self.aborting = True
            self.last_press_s = now
            self.signal_name = signal.Signals(signum).name
            raise KeyboardInterrupt(self.signal_name)
        if signum != signal.SIGINT:
            return  # a SIGTERM while stopping: it is stopping already
        if now - self.last_press_s <= SECOND_PRESS_S:
            self.last_press_s = now
            raise LandAllNow("second Ctrl-C")
        self.last_press_s = now
        self.log(
            f"stopping the vehicles; press Ctrl-C again within {SECOND_PRESS_S:g} s to land them all at once"
        )

    def begin(self) -> None:
        """The run is stopping by itself (not by a signal): a Ctrl-C from now on is a second press."""
        if not self.aborting:
            self.aborting = True
            self.last_press_s = -float("inf")


def abort_mode(session: VehicleSession, action: AbortAction) -> str:
    """The mode that carries out ``action`` on this vehicle (its profile's hold, land or return mode)."""
    p = session.profile
    return {"hold": p.hold_mode, "land": p.land_mode, "rtl": p.rtl_mode}[action]


def stop_all(ticker: Ticker, sessions: Sequence[VehicleSession], action: AbortAction) -> None:
    """Every vehicle into the abort action's mode, healthiest link first; no setpoint after it.

    ``hold`` is :meth:`VehicleSession.hold` (a zero-velocity target at its position first, as every game
    ends); ``land`` and ``rtl`` switch mode only. Failures are logged, never raised.
    """
    if action == "hold":
        hold_all(ticker, sessions)
        return
    ticker.supervisor.release()
    ticker.mux.streams.clear()
    for session in sorted(sessions, key=lambda s: not s.link_healthy):
        if session.profile_ is None or session.link.heartbeat is None:
            continue
        _switch(ticker, session, abort_mode(session, action), action)


def _switch(ticker: Ticker, session: VehicleSession, mode: str, action: str) -> None:
    """One vehicle into ``mode``, waiting for its heartbeat to show it; failures are logged."""
    link = session.link
    try:
        link.send_set_mode(mode)
        link.wait_until(lambda: link.in_mode(mode), MODE_WAIT_S, f"mode {mode}", pump=ticker.pump_holding)
        session.event(f"abort: {action}, in {link.mode_name}")
    except Exception as exc:  # stopping must go on to the next vehicle
        session.event(f"abort: could not switch to {mode}: {exc}", "warning")


def land_all_now(ticker: Ticker, sessions: Sequence[VehicleSession]) -> None:
    """Every vehicle's land mode, all commands out at once, then the answers; sent again to the silent ones."""
    ticker.supervisor.release()
    ticker.mux.streams.clear()
    waiting = [s for s in sessions if s.profile_ is not None and s.link.heartbeat is not None]
    for attempt in range(3):
        for s in waiting:
            s.link.acks.pop(M.MAV_CMD_DO_SET_MODE, None)
            params = s.link.modes.set_mode_params(s.profile.land_mode)
            if params is None:
                continue
            sysid, compid = s.link.target
            p = (list(params) + [0.0] * 7)[:7]
            try:
                s.link.send(s.link.mav.command_long_encode(sysid, compid, M.MAV_CMD_DO_SET_MODE, attempt, *p))
            except (LinkError, OSError) as exc:
                s.event(f"land now: {exc}", "warning")
        deadline = time.monotonic() + LAND_ACK_WAIT_S
        while waiting and time.monotonic() < deadline:
            ticker.mux.wait_any(0.02)
            waiting = [s for s in waiting if not s.link.acks.get(M.MAV_CMD_DO_SET_MODE)]
        if not waiting:
            break
    for s in sessions:
        if s.profile_ is None:
            continue
        acks = s.link.acks.get(M.MAV_CMD_DO_SET_MODE) or []
        if not acks:
            s.event(f"land now: no answer to {s.profile.land_mode}", "warning")
        elif acks[-1].result != M.MAV_RESULT_ACCEPTED:
            s.event(f"land now: {s.profile.land_mode} refused ({acks[-1].result})", "warning")
        else:
            s.event(f"land now: {s.profile.land_mode} accepted (second Ctrl-C)")
