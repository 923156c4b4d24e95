"""The bridge's one error: the firmware stopped answering."""

from __future__ import annotations

__all__ = ["FirmwareLostError"]


class FirmwareLostError(RuntimeError):
    """The firmware stopped answering (it exited, or hangs): the physics process ends with one line, exit 1."""
