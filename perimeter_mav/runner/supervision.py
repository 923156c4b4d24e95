"""Watching what the vehicles really do: armed state and mode against what the runner asked for.

The runner tells the :class:`Supervisor` what each vehicle should be doing (armed or not, which modes are
acceptable) whenever it changes something itself. Every time the runner looks at its links it asks the
supervisor to check the latest heartbeats; a vehicle that disarmed, or changed mode without the runner
asking (a pilot taking over on the ground station, a failsafe RTL or LAND, an auto-disarm on the ground),
raises :class:`SupervisionError` naming the vehicle, its mode and the autopilot's last message, and the
game ends with ``terminal_event`` ``vehicle_disarmed`` or ``mode_changed``.

Once the game's fence is on a vehicle (:meth:`Supervisor.watch_fence`) the supervisor also watches for the
autopilot reporting a breach, whichever way its stack says it: ArduPilot's FENCE_STATUS ``breach_status``
and the SYS_STATUS geofence bit unhealthy (Rover says nothing else), ArduCopter's "Polygon fence breached",
PX4's "Geofence: ..." (PX4 has neither message nor bit). A breach ends the game with ``fence_breached`` and
the autopilot's words, before the mode change that its action brings; the runner then leaves that vehicle to
its autopilot (a mode change during PX4's hold would be a takeover that cancels its return or landing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from perimeter_mav.link.vehicle_link import Heartbeat, StatusText, VehicleLink
from perimeter_mav.mavwire import mavlink2 as M

VEHICLE_DISARMED = "vehicle_disarmed"
MODE_CHANGED = "mode_changed"
FENCE_BREACHED = "fence_breached"
_BREACH_TYPES = {1: "minimum altitude", 2: "maximum altitude", 3: "boundary"}  # FENCE_BREACH


class SupervisionError(RuntimeError):
    """A vehicle did something the runner did not ask for; ``event`` is the terminal event it ends with."""

    def __init__(self, event: str, role: str, text: str) -> None:
        self.event, self.role = event, role
        super().__init__(text)


@dataclass(slots=True)
class Expectation:
    """What one vehicle should show: ``armed`` (None: not watched) and the acceptable modes (empty: any)."""

    armed: bool | None = None
    modes: set[str] = field(default_factory=set)
    fence_since_s: float = math.inf  # the link's clock when the game's fence went on (inf: not watched)


class Supervisor:
    """Checks each vehicle's heartbeat against the runner's expectation (see the module docstring)."""

    def __init__(self) -> None:
        self._expect: dict[str, Expectation] = {}
        self._links: dict[str, VehicleLink] = {}
        # the heartbeat each vehicle last passed with (the runner checks every tick, heartbeats come at a
        # few Hz: the same heartbeat against the same expectation passes again); any expect() forgets it
        self._passed: dict[str, Heartbeat] = {}
        # the fence reports (frozen records: a new one per message) each vehicle last showed no breach with
        self._fence_quiet: dict[str, tuple[object, object, object]] = {}

    def watch(self, role: str, link: VehicleLink) -> None:
        """Start watching ``link`` as ``role`` (nothing is expected until :meth:`expect`)."""
        self._links[role] = link
        self._expect.setdefault(role, Expectation())

    def expect(self, role: str, *, armed: bool | None = None, modes: set[str] | None = None) -> None:
        """Set what ``role`` should show from now on (arguments left out keep their value)."""
        e = self._expect.setdefault(role, Expectation())
        self._passed.pop(role, None)
        if armed is not None:
            e.armed = armed
        if modes is not None:
            e.modes = set(modes)

    def allow_mode(self, role: str, mode: str) -> None:
        """Accept ``mode`` as well (a mode change the runner is making right now; any mode: unchanged)."""
        e = self._expect.setdefault(role, Expectation())
        self._passed.pop(role, None)
        if e.modes:
            e.modes.add(mode)

    def watch_fence(self, role: str) -> None:
        """From now on, a fence breach the autopilot reports ends the run (``fence_breached``)."""
        e = self._expect.setdefault(role, Expectation())
        e.fence_since_s = self._links[role].clock()
        self._fence_quiet.pop(role, None)

    def release(self, role: str | None = None) -> None:
        """Stop watching ``role`` (all vehicles with None): the runner is handing them back."""
        for r in [role] if role is not None else list(self._expect):
            self._expect[r] = Expectation()
            self._passed.pop(r, None)
            self._fence_quiet.pop(r, None)

    def forget(self, role: str) -> None:
        """Stop watching ``role`` for good (its vehicle left the run)."""
        self._links.pop(role, None)
        self._expect.pop(role, None)
        self._passed.pop(role, None)
        self._fence_quiet.pop(role, None)

    def check(self) -> None:
        """Raise :class:`SupervisionError` for the first vehicle that is not as expected."""
        passed = self._passed
        for role, link in self._links.items():
            e = self._expect.get(role)
            if e is None:
                continue
            if e.fence_since_s < math.inf:
                said, fs, ss = reports = (link.fence_breach_text, link.fence_status, link.sys_status)
                quiet = self._fence_quiet.get(role)
                if quiet is None or quiet[0] is not said or quiet[1] is not fs or quiet[2] is not ss:
                    words = fence_breach_words(link, e.fence_since_s)  # (a function of these reports)
                    if words is not None:
                        raise SupervisionError(
                            FENCE_BREACHED,
                            role,
                            f"{role}: the autopilot reports a fence breach: {words} (mode {link.mode_name}); "
                            "its own fence action has it, the runner leaves it alone",
                        )
                    self._fence_quiet[role] = reports
            hb = link.heartbeat
            if hb is None or passed.get(role) is hb:
                continue
            if e.armed and not hb.armed:
                raise SupervisionError(
                    VEHICLE_DISARMED,
                    role,
                    f"{role}: the vehicle disarmed itself or was disarmed (mode {link.mode_name})"
                    + _last_words(link),
                )
            if e.modes and link.mode_name not in e.modes:
                raise SupervisionError(
                    MODE_CHANGED,
                    role,
                    f"{role}: mode changed to {link.mode_name} without the runner asking "
                    f"(expected {' or '.join(sorted(e.modes))})" + _last_words(link),
                )
            passed[role] = hb


def fence_breach_words(link: VehicleLink, since_s: float) -> str | None:
    """The autopilot's report of a fence breach since ``since_s`` (the link's clock), in its words; else None."""
    said = link.fence_breach_text
    if said is not None and said.rx_mono_s >= since_s:
        return f'"{said.text}"'
    fs = link.fence_status
    sys_status = link.sys_status
    unhealthy = sys_status is not None and sys_status.sensor_state(M.MAV_SYS_STATUS_GEOFENCE) == "unhealthy"
    if (fs is not None and fs.breached and fs.rx_mono_s >= since_s) or unhealthy:
        what = "FENCE_STATUS breach" if fs is not None and fs.breached else "SYS_STATUS geofence unhealthy"
        if fs is not None and fs.breached:
            what += f" ({_BREACH_TYPES.get(fs.breach_type, str(fs.breach_type))}, breach {fs.breach_count})"
        st = _fence_text(link, since_s)
        return what + (f', "{st.text}"' if st is not None else "")
    return None


def _fence_text(link: VehicleLink, since_s: float) -> StatusText | None:
    """The newest STATUSTEXT since ``since_s`` that speaks of the fence, not whatever was said last.

    Real ArduCopter sends FENCE_STATUS before its "Polygon fence breached": the newest text then may be an
    EKF message.
    """
    for st in reversed(link.statustexts):
        if st.rx_mono_s < since_s:
            return None
        if "fence" in st.text.lower():
            return st
    return None


def _last_words(link: VehicleLink) -> str:
    st = link.last_statustext()
    return f'; the autopilot\'s last message: "{st.text}"' if st is not None else ""
