"""The shipped JSBSim aircraft is the paper's quadrotor: same mass, inertia, geometry as quad_paper.toml."""

import math
import os

import numpy as np
import pytest

from sim.dynamics.airframe import GRAVITY_MPS2, load_quad_airframe
from sim.jsbsim.backend import _CONTACT_K_N_PER_M, AIRCRAFT_DIR, PLANET_FILE, aircraft_xml_values
from sim.jsbsim.frames import (
    KG_PER_SLUG,
    KGM2_PER_SLUGFT2,
    M_PER_FT,
    geodetic_to_ned,
    jsbsim_to_native,
    ned_to_geodetic,
)
from sim.models import make_vehicle

AF = load_quad_airframe("quad_paper")


def test_xml_matches_airframe():
    v = aircraft_xml_values()
    assert v["mass_kg"] == pytest.approx(AF.mass_kg, rel=1e-9)
    assert v["inertia_xx_kgm2"] == pytest.approx(AF.inertia_xx_kgm2, rel=1e-9)
    assert v["inertia_yy_kgm2"] == pytest.approx(AF.inertia_yy_kgm2, rel=1e-9)
    assert v["inertia_zz_kgm2"] == pytest.approx(AF.inertia_zz_kgm2, rel=1e-9)
    assert v["rotor_offset_m"] == pytest.approx(AF.arm_length_m / math.sqrt(2.0), abs=1e-5)
    # contacts sit one static deflection below the CG: the CG rests at z_ned = 0
    assert v["contact_below_cg_m"] == pytest.approx(
        AF.mass_kg * GRAVITY_MPS2 / (4 * _CONTACT_K_N_PER_M), abs=1e-6
    )


def test_package_data_present():
    assert (AIRCRAFT_DIR / "quad_paper" / "quad_paper.xml").is_file()
    assert PLANET_FILE.is_file()


def test_jsbsim_loaded_mass_inertia_and_gravity():
    q = make_vehicle("quad", fdm="jsbsim")
    fdm = q.plant.fdm
    assert fdm["inertia/mass-slugs"] * KG_PER_SLUG == pytest.approx(AF.mass_kg, rel=1e-6)
    # JSBSim converts KG*M2 with its own rounded factor: agrees to 1e-4
    assert fdm["inertia/ixx-slugs_ft2"] * KGM2_PER_SLUGFT2 == pytest.approx(AF.inertia_xx_kgm2, rel=2e-4)
    assert fdm["inertia/izz-slugs_ft2"] * KGM2_PER_SLUGFT2 == pytest.approx(AF.inertia_zz_kgm2, rel=2e-4)
    # sea-level gravity of the project's planet is the native g
    assert fdm["accelerations/gravity-ft_sec2"] * M_PER_FT == pytest.approx(GRAVITY_MPS2, rel=1e-7)
    assert os.environ.get("JSBSIM_DEBUG") == "0"


def test_other_airframe_values_reach_jsbsim():
    q = make_vehicle("quad", fdm="jsbsim", params={"mass_kg": 2.2, "inertia_zz_kgm2": 0.06})
    assert q.plant.fdm["inertia/mass-slugs"] * KG_PER_SLUG == pytest.approx(2.2, rel=1e-6)
    assert q.plant.fdm["inertia/izz-slugs_ft2"] * KGM2_PER_SLUGFT2 == pytest.approx(0.06, rel=2e-4)
    q.set_armed(True)
    q.reset(np.array([0.0, 0.0, -5.0]))
    q.step(4.0)
    assert q.state.extra["thrust_n"] == pytest.approx(2.2 * GRAVITY_MPS2, rel=1e-5)
    assert abs(q.state.pos_ned_m[2] + 5.0) < 1e-3


@pytest.mark.parametrize("pos", [(0.0, 0.0, 0.0), (120.0, -80.0, -35.0), (-3000.0, 2500.0, -400.0)])
def test_geodetic_round_trip(pos):
    lat, lon, h = ned_to_geodetic(np.array(pos))
    assert np.allclose(geodetic_to_ned(lat, lon, h), pos, atol=1e-6)


def test_frames_identity_and_axes():
    raw = np.zeros(12)
    x = np.zeros(18)
    lat, lon, h = ned_to_geodetic(np.array([10.0, 20.0, -30.0]))
    raw[0:3] = lat, lon, h / M_PER_FT
    raw[3:6] = np.array([1.0, 2.0, 3.0]) / M_PER_FT
    raw[8] = 1.5 * math.pi  # JSBSim psi runs 0..2pi: -90 deg
    raw[9:12] = 0.1, 0.2, 0.3
    jsbsim_to_native(raw, x)
    assert np.allclose(x[0:3], [10.0, 20.0, -30.0], atol=1e-6)
    # local-level frame 22 m from home is tilted by 22 m / R = 3.5e-6 rad: velocities agree to that
    assert np.allclose(x[3:6], [1.0, 2.0, 3.0], atol=2e-5)
    yaw = math.atan2(2 * (x[6] * x[9] + x[7] * x[8]), 1 - 2 * (x[8] ** 2 + x[9] ** 2))
    assert yaw == pytest.approx(-math.pi / 2, abs=1e-5)
    assert np.allclose(x[10:13], [0.1, 0.2, 0.3])
    assert np.linalg.norm(x[6:10]) == pytest.approx(1.0, abs=1e-12)
