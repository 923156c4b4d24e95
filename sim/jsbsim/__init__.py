"""JSBSim flight-dynamics backend for the quadrotor (``make_vehicle("quad", fdm="jsbsim")``).

See :mod:`sim.jsbsim.backend` and docs/jsbsim-and-wind.md. Importing this package does not import
``jsbsim``; building a model does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sim.jsbsim.backend import JSBSimQuadModel

__all__ = ["JSBSimQuadModel"]


def __getattr__(name: str) -> Any:
    """Lazy access to :class:`JSBSimQuadModel` (keeps ``import sim.jsbsim`` cheap)."""
    if name == "JSBSimQuadModel":
        from sim.jsbsim.backend import JSBSimQuadModel

        return JSBSimQuadModel
    raise AttributeError(name)
