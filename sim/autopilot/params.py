"""Autopilot parameters: the flight stack's own names, units and types, mapped onto the model's limits.

A :class:`ParamSpec` names one parameter as ArduPilot or PX4 spell it (``WPNAV_SPEED`` in cm/s,
``MPC_XY_VEL_MAX`` in m/s, ...). Those with a ``generic`` name are pushed into the vehicle model
(``max_speed_xy_mps`` ...) after multiplying by ``to_generic``; the others are read by the autopilot
behaviour itself (timeouts, fence, failsafe actions, system id).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


class ParamError(KeyError):
    """An unknown parameter name or an unacceptable value."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "parameter error"


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One autopilot parameter.

    ``is_int`` selects MAV_PARAM_TYPE_INT32 (else REAL32). ``generic`` is the model parameter it drives
    and ``to_generic`` the factor from this parameter's unit to the model's SI unit.
    """

    name: str
    default: float
    is_int: bool = False
    min_value: float = -math.inf
    max_value: float = math.inf
    generic: str | None = None
    to_generic: float = 1.0
    doc: str = ""


class ParamTable:
    """The ordered parameter set of one autopilot instance with current values."""

    def __init__(self, specs: list[ParamSpec]):
        self._specs = {s.name: s for s in specs}
        self._order = [s.name for s in specs]
        self._values = {s.name: float(s.default) for s in specs}
        self.version = 0  # bumped by every set: what is derived from the values may be cached by it

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __len__(self) -> int:
        return len(self._order)

    @property
    def names(self) -> list[str]:
        """Parameter names in index order (the PARAM_VALUE param_index)."""
        return list(self._order)

    def spec(self, name: str) -> ParamSpec:
        """The spec of ``name``; raises :class:`ParamError` for unknown names."""
        try:
            return self._specs[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def index(self, name: str) -> int:
        """Index of ``name`` in the list."""
        self.spec(name)
        return self._order.index(name)

    def get(self, name: str) -> float:
        """Current value of ``name``."""
        self.spec(name)
        return self._values[name]

    def set(self, name: str, value: float) -> float:
        """Set ``name`` (rounded for integer params, range-checked); returns the stored value."""
        spec = self.spec(name)
        v = float(value)
        if not math.isfinite(v):
            raise ParamError(f"parameter {name}: value {value!r} is not finite")
        if spec.is_int:
            v = float(round(v))
        if not spec.min_value <= v <= spec.max_value:
            raise ParamError(
                f"parameter {name}: value {v:g} outside [{spec.min_value:g}, {spec.max_value:g}]"
            )
        self._values[name] = v
        self.version += 1
        return v

    def generic_values(self) -> dict[str, float]:
        """The model parameters implied by the current values."""
        out: dict[str, float] = {}
        for name in self._order:
            spec = self._specs[name]
            if spec.generic is not None:
                out[spec.generic] = self._values[name] * spec.to_generic
        return out
