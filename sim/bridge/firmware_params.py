"""The firmware's parameter files, read by the physics: one source for what both sides must agree on.

The ESC constants (ArduPilot ``MOT_PWM_MIN`` / ``MOT_SPIN_MIN`` / ``MOT_THST_EXPO``, PX4 ``THR_MDL_FAC``),
the rover's wheel geometry (PX4 ``RD_WHEEL_TRACK``, ``RO_MAX_THR_SPEED``) and the magnetic declination the
estimator is told (PX4 ``EKF2_MAG_DECL``) are read from the files the firmware itself loads
(``mission/ardupilot/*.parm``, ``mission/px4/airframes/*``), so the plant's motor map cannot drift from the
firmware's thrust model.

- ArduPilot ``.parm``: one ``NAME VALUE`` (or ``NAME,VALUE``) per line, ``#`` comments; a later file
  overrides an earlier one, as SITL's ``--defaults a,b`` does.
- PX4 airframe: ``param set-default NAME VALUE`` (and ``param set``) lines of the shell script.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from pathlib import Path

__all__ = ["FirmwareParamsError", "read_ardupilot_parm", "read_params", "read_px4_airframe"]

_PX4_LINE = re.compile(r"^\s*param\s+(?:set-default|set)\s+([A-Z0-9_]+)\s+(\S+)")
_NAME = re.compile(r"^[A-Z][A-Z0-9_]*$")


class FirmwareParamsError(ValueError):
    """A parameter file that cannot be read: names the file, the line and what is accepted."""


def _number(path: Path, lineno: int, name: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FirmwareParamsError(f"{path}:{lineno}: {name} = {text!r}: accepted a number") from None
    if not math.isfinite(value):
        raise FirmwareParamsError(f"{path}:{lineno}: {name} = {text!r}: accepted a finite number")
    return value


def _text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise FirmwareParamsError(f"cannot read the parameter file {path}: {exc}") from None


def read_ardupilot_parm(path: str | Path) -> dict[str, float]:
    """The ``NAME VALUE`` lines of an ArduPilot parameter file (``#`` starts a comment)."""
    p = Path(path)
    out: dict[str, float] = {}
    for lineno, raw in enumerate(_text(p).splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 2 or not _NAME.match(parts[0]):
            raise FirmwareParamsError(
                f"{p}:{lineno}: {raw.strip()!r}: accepted 'NAME VALUE' (ArduPilot .parm)"
            )
        out[parts[0]] = _number(p, lineno, parts[0], parts[1])
    return out


def read_px4_airframe(path: str | Path) -> dict[str, float]:
    """The ``param set-default NAME VALUE`` (and ``param set``) values of a PX4 airframe file."""
    p = Path(path)
    out: dict[str, float] = {}
    for lineno, raw in enumerate(_text(p).splitlines(), 1):
        m = _PX4_LINE.match(raw.split("#", 1)[0])
        if m:
            out[m[1]] = _number(p, lineno, m[1], m[2])
    return out


#: each stack's parameter-file reader
READERS = {"ardupilot": read_ardupilot_parm, "px4": read_px4_airframe}


def read_params(paths: Iterable[str | Path], *, flavour: str) -> dict[str, float]:
    """Every file of ``paths`` in order (a later one overrides), as ``flavour`` ("ardupilot" | "px4") reads them."""
    reader = READERS[flavour]
    out: dict[str, float] = {}
    for path in paths:
        out.update(reader(path))
    return out
