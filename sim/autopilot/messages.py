"""What the protocol's rooms answer with, and the two rules every one of them follows.

- :class:`Reply`: a message to send, to the requester or to every link; the lockstep directives
  :class:`Advance` and :class:`Reset` (with the :class:`VehicleSetup` a reset rebuilds the vehicle with)
  that only the I/O layer can carry out, because they step the clock or replace the vehicle;
- :func:`addressed_to`: a message is for this vehicle when its target system is ours (or 0, broadcast) and
  its target component the autopilot (or 0);
- :func:`ack`: every command gets exactly one COMMAND_ACK, after the STATUSTEXTs that explain it.

No sockets, no state: the rooms (``commands.py``, ``param_protocol.py``, ``missions.py``, ``setpoints.py``,
``streams.py``, ``lockstep.py``, ``telemetry.py``) and ``protocol.py`` import this module, and it imports
none of them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.flavour import Outcome

if TYPE_CHECKING:
    from sim.autopilot.core import Autopilot

MsgId = int
COMP_AUTOPILOT = mav.MAV_COMP_ID_AUTOPILOT1

#: SET_POSITION_TARGET_* / POSITION_TARGET_LOCAL_NED type_mask bits (a set bit: that field is not given)
TYPE_MASK_POS = (
    mav.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
TYPE_MASK_VEL = (
    mav.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
TYPE_MASK_ACC = (
    mav.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
TYPE_MASK_FORCE = mav.POSITION_TARGET_TYPEMASK_FORCE_SET
TYPE_MASK_YAW = mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE
TYPE_MASK_YAW_RATE = mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE


@dataclass(frozen=True, slots=True)
class Reply:
    """A message to send: to the peer that sent the request, or to every peer (``to_all``)."""

    msg: mav.MAVLink_message
    to_all: bool = False


@dataclass(frozen=True, slots=True)
class VehicleSetup:
    """What a lockstep reset may change from the command line's boot: home, seed, two airframe scales.

    ``home`` is ``(lat_deg, lon_deg, alt_m, heading_deg)``; ``thrust_scale`` multiplies the rotors' thrust
    coefficient and ``motor_tau_scale`` the motor time constant (the experiments' motor tolerances).
    """

    home: tuple[float, float, float, float]
    seed: int = 0
    thrust_scale: float = 1.0
    motor_tau_scale: float = 1.0


@dataclass(frozen=True, slots=True)
class Reset:
    """Lockstep directive for the I/O layer: rebuild the vehicle as at boot with ``setup``, then ACK."""

    setup: VehicleSetup
    target_system: int
    target_component: int


@dataclass(frozen=True, slots=True)
class Advance:
    """Lockstep directive for the I/O layer: step to a sim time, emit due telemetry, then ACK last.

    Legacy form (``target_ms is None``): step ``ticks`` ticks from now. Exactly-once form (param3 = 1):
    advance TO ``target_ms``; a request for a time already reached is a repeat and is answered by replaying
    the interval's frames without stepping; ``setpoint_stamp`` (param4, 0 = no check) is the
    ``time_boot_ms`` of the last position target the client sent before asking, so a lost target is
    noticed before time moves (docs/sim-mavlink.md, "The lockstep protocol").
    """

    ticks: int
    target_system: int
    target_component: int
    target_ms: int | None = None
    setpoint_stamp: int = 0


Directive = Advance | Reset
#: what a command handler returns: the replies, and a directive for the I/O layer (or None)
Handled = tuple[list[Reply], Advance | Reset | None]


def addressed_to(sysid: int, target_system: int, target_component: int | None = None) -> bool:
    """Whether a message with these targets is for system ``sysid``'s autopilot (0 = broadcast)."""
    if target_system not in (0, sysid):
        return False
    return target_component is None or target_component in (0, COMP_AUTOPILOT)


def statustexts(autopilot: Autopilot) -> list[mav.MAVLink_message]:
    """STATUSTEXT messages the autopilot queued since the last call (the queue is emptied).

    A text over 50 characters is cut there (ArduPilot), or sent in chunks of 50 sharing a nonzero ``id``
    with ``chunk_seq`` 0, 1, ... (PX4; a last chunk of exactly 50 is followed by an empty one).
    """
    if not autopilot.statustexts:
        return []  # (most ticks)
    out = []
    chunks = autopilot.flavour.statustext_chunks
    for sev, text in autopilot.statustexts:
        raw = text.encode("ascii", "replace")
        if not chunks or len(raw) <= 50:
            out.append(mav.MAVLink_statustext_message(sev, raw[:50]))
            continue
        autopilot.statustext_id = autopilot.statustext_id % 65535 + 1
        parts = [raw[i : i + 50] for i in range(0, len(raw), 50)]
        if len(parts[-1]) == 50:
            parts.append(b"")
        for seq, part in enumerate(parts):
            out.append(mav.MAVLink_statustext_message(sev, part, autopilot.statustext_id, seq))
    autopilot.statustexts.clear()
    return out


def ack(autopilot: Autopilot, msg: mav.MAVLink_message, command: int, out: Outcome | int) -> list[Reply]:
    """The COMMAND_ACK of ``command`` to ``msg``'s sender, after the STATUSTEXTs (to every link) it explains."""
    outcome = out if isinstance(out, Outcome) else Outcome(out)
    if outcome.text:
        autopilot.say(outcome.text, outcome.severity)
    reply = mav.MAVLink_command_ack_message(
        command, outcome.result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
    )
    return [Reply(m, to_all=True) for m in statustexts(autopilot)] + [Reply(reply)]
