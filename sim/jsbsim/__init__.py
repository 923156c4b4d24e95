"""JSBSim flight-dynamics backend for the quadrotor (``make_vehicle("quad", fdm="jsbsim")``).

The plant is :class:`sim.jsbsim.backend.JSBSimQuadPlant`; see docs/jsbsim-and-wind.md. Importing this
package does not import ``jsbsim``; building a model does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sim.jsbsim.backend import JSBSimQuadPlant

__all__ = ["JSBSimQuadPlant"]


def __getattr__(name: str) -> Any:
    """Lazy access to :class:`JSBSimQuadPlant` (keeps ``import sim.jsbsim`` cheap)."""
    if name == "JSBSimQuadPlant":
        from sim.jsbsim.backend import JSBSimQuadPlant

        return JSBSimQuadPlant
    raise AttributeError(name)
