"""The project's airframes for real firmware on perimeter-sim's physics: the files in ``mission/``.

``mission/ardupilot/quad_paper.parm`` and ``rover_paper.parm`` (loaded after ArduPilot's own default
parameters), ``mission/px4/airframes/24001_none_perimeter_quad`` and ``24002_none_perimeter_rover`` (installed
into a copy of PX4's ROMFS): docs/firmware-physics.md, "Airframes". The physics process reads its ESC map
from the same files.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from perimeter_mav.runner.firmware import FirmwareAirframes

__all__ = ["firmware_airframes"]


def firmware_airframes() -> FirmwareAirframes:
    """The four airframe files (paths on disk)."""
    root = Path(str(files("mission")))
    return FirmwareAirframes(
        ardupilot_quad=root / "ardupilot" / "quad_paper.parm",
        ardupilot_rover=root / "ardupilot" / "rover_paper.parm",
        px4_quad=root / "px4" / "airframes" / "24001_none_perimeter_quad",
        px4_rover=root / "px4" / "airframes" / "24002_none_perimeter_rover",
    )
