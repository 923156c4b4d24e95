"""The parameter protocol: PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET and the PARAM_VALUE answers.

The values live in the autopilot's :class:`~sim.autopilot.params.ParamTable`; this room encodes them as the
stack does (INT32 parameters bytewise on PX4, as a C cast of the value on ArduPilot:
``Flavour.int_params_bytewise``) and decodes PARAM_SET the same way; PX4 ignores a PARAM_SET whose type is not the parameter's ("param types
mismatch": an INT32 parameter set as REAL32 gets no answer). A PARAM_SET's echo goes to every link.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

from perimeter_mav.mavwire import mavlink2 as mav
from sim.autopilot.core import Autopilot
from sim.autopilot.messages import Reply, addressed_to, statustexts
from sim.autopilot.params import ParamError

if TYPE_CHECKING:
    from sim.autopilot.streams import StreamSchedule


class ParamProtocol:
    """The PARAM_* messages of one vehicle."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.autopilot = autopilot

    def param_value(self, name: str) -> mav.MAVLink_message:
        """PARAM_VALUE for ``name`` (PX4 INT32 bytewise-encoded, ArduPilot C-cast)."""
        table = self.autopilot.params
        spec = table.spec(name)
        value = table.get(name)
        if spec.is_int:
            ptype = mav.MAV_PARAM_TYPE_INT32
            if self.autopilot.flavour.int_params_bytewise:
                value = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        else:
            ptype = mav.MAV_PARAM_TYPE_REAL32
        return mav.MAVLink_param_value_message(name.encode(), value, ptype, len(table), table.index(name))

    def request_list(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """PARAM_REQUEST_LIST: every PARAM_VALUE, in index order."""
        if not addressed_to(self.autopilot.sysid, msg.target_system, msg.target_component):
            return []
        return [Reply(self.param_value(n)) for n in self.autopilot.params.names]

    def request_read(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """PARAM_REQUEST_READ by index (>= 0) or by name; nothing for an unknown one."""
        if not addressed_to(self.autopilot.sysid, msg.target_system, msg.target_component):
            return []
        names = self.autopilot.params.names
        if msg.param_index >= 0:
            if msg.param_index >= len(names):
                return []
            return [Reply(self.param_value(names[msg.param_index]))]
        name = _param_name(msg.param_id)
        if name not in self.autopilot.params:
            return []
        return [Reply(self.param_value(name))]

    def set(self, msg: mav.MAVLink_message, streams: StreamSchedule) -> list[Reply]:
        """PARAM_SET: stored (range-checked; a refusal says why), then echoed to every link."""
        if not addressed_to(self.autopilot.sysid, msg.target_system, msg.target_component):
            return []
        name = _param_name(msg.param_id)
        if name not in self.autopilot.params:
            self.autopilot.say(f"Unknown parameter {name}", mav.MAV_SEVERITY_WARNING)
            return [Reply(m, to_all=True) for m in statustexts(self.autopilot)]
        value = float(msg.param_value)
        spec = self.autopilot.params.spec(name)
        if self.autopilot.flavour.strict_param_types and spec.is_int != (
            msg.param_type != mav.MAV_PARAM_TYPE_REAL32
        ):
            return []  # PX4 mavlink_parameters.cpp: "param types mismatch", and no PARAM_VALUE
        bytewise = self.autopilot.flavour.int_params_bytewise
        if spec.is_int and bytewise and msg.param_type == mav.MAV_PARAM_TYPE_INT32:
            value = float(struct.unpack("<i", struct.pack("<f", msg.param_value))[0])
        try:
            self.autopilot.set_param(name, value)
        except ParamError as exc:
            self.autopilot.say(str(exc), mav.MAV_SEVERITY_WARNING)
        return [Reply(m, to_all=True) for m in statustexts(self.autopilot)] + [
            Reply(self.param_value(name), to_all=True)
        ]


def _param_name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0].strip()
