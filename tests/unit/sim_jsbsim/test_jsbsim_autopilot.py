"""The autopilot layer flies the JSBSim quad exactly as the native one (it cannot tell them apart)."""

import numpy as np
import pytest

from sim.autopilot.ardupilot import ArduPilotFlavour
from sim.autopilot.core import Autopilot
from sim.models import make_vehicle
from sim.wind import parse_wind

GUIDED = 4


def takeoff_to(fdm, alt_m=5.0, seconds=12.0, wind=None):
    ap = Autopilot(ArduPilotFlavour("quad"), make_vehicle("quad", fdm=fdm, wind=wind))
    for _ in range(150):  # past ready_after_s
        ap.step()
    for outcome in (ap.set_mode_custom(GUIDED), ap.arm(), ap.takeoff(alt_m)):
        assert outcome.result == 0, outcome.text  # MAV_RESULT_ACCEPTED
    zs = []
    for _ in range(round(seconds / ap.tick_s)):
        ap.step()
        zs.append(ap.model.state.pos_ned_m[2])
    return ap, np.array(zs)


@pytest.mark.parametrize("wind", [None, "steady=2,0,0"])
def test_guided_takeoff_same_on_both_backends(wind):
    w = parse_wind(wind)
    _, z_n = takeoff_to("native", wind=w)
    ap_j, z_j = takeoff_to("jsbsim", wind=w)
    assert z_j[-1] == pytest.approx(-5.0, abs=0.05)
    assert np.max(np.abs(z_n - z_j)) < 0.01
    assert ap_j.armed and not ap_j.model.state.on_ground
