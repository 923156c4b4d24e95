"""The quadrotor on JSBSim: rigid body, atmosphere, wind and ground reactions from JSBSim 1.3.3.

:class:`JSBSimQuadModel` implements :class:`sim.vehicle.VehicleModel` like :class:`sim.models.QuadModel`
and runs the SAME reference shaper, SO(3) controller and mixer (``sim.control``, called as they are), the
same land-detection rule and the same parameter names; only the dynamics underneath differ:

- JSBSim (``aircraft/quad_paper/quad_paper.xml``, on the non-rotating sphere ``aircraft/flat_planet.xml``
  with g = 9.80665 m/s^2) integrates the 6-DOF rigid body with its own integrators (JSBSim defaults:
  Adams-Bashforth 2 for translational rates, 3 for positions, rectangular Euler for rotation) at
  ``physics_hz``, computes the linear body drag from its air-relative body velocities (wind included)
  and the ground reactions from four spring-damper contacts;
- every physics step Python advances the four motors (first-order lag, exact discretisation), and writes
  each rotor's thrust ``k_f w_i^2`` (lbf) into the external force ``rotor<i>`` at the rotor's position,
  and the summed reaction torque into the external moment ``rotor_yaw`` (lbf ft). JSBSim applies forces
  written before ``run()`` from its next integration step on (its derivatives come from the previous
  frame): a pure 1-physics-step delay (1 ms), negligible beside the 35 ms motor lag;
- frames and units are converted in :mod:`sim.jsbsim.frames` (geodetic / local-level NED / ft, lbf ->
  home NED / FRD / SI).

Wind (:class:`sim.wind.WindConfig`): steady wind and the Dryden turbulence of :class:`sim.wind.WindField`
go into JSBSim's ``atmosphere/wind-{north,east,down}-fps`` (updated on the 100 Hz wind grid); the
1-cosine gust is JSBSim's own ``atmosphere/cosine-gust`` (local frame, ramp-up = ramp-down = T/2,
started at ``gust_start_s``). JSBSim's own Milspec/Tustin turbulence is left off: it scales with
airspeed and nearly vanishes at hover.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from sim.control.position import (
    F_POS,
    N_S,
    S_ACC,
    S_JERK,
    S_POS,
    S_VEL,
    S_YAW,
    S_YAW_ACC,
    S_YAW_RATE,
    T_POS,
    limits_vector,
    shaper_reset,
    shaper_step,
)
from sim.control.so3 import gains_vector, mix, so3_control
from sim.dynamics.airframe import GRAVITY_MPS2, QuadAirframe
from sim.dynamics.quadrotor import (
    N_X,
    P_KF,
    P_KM,
    P_W_MIN,
    X_CHARGE,
    X_POS,
    X_ROTOR,
    battery_update,
    initial_state,
    quad_param_vector,
    quad_vehicle_state,
)
from sim.jsbsim.frames import (
    M_PER_FT,
    N_PER_LBF,
    N_RAW,
    NM_PER_LBFT,
    RAW_PROPERTIES,
    jsbsim_to_native,
    ned_to_geodetic,
)
from sim.models import LAND_PUSH_M, QuadModel, _steps_for
from sim.rotation import yaw_from_quat
from sim.vehicle import MotionRef, VehicleState
from sim.wind import JSBSIM_SEVERITY, WindConfig, WindField, preset_w20_mps

__all__ = ["AIRCRAFT_DIR", "PLANET_FILE", "JSBSimError", "JSBSimQuadModel", "aircraft_xml_values"]

PKG_DIR = Path(__file__).resolve().parent
AIRCRAFT_DIR = PKG_DIR / "aircraft"
AIRCRAFT_NAME = "quad_paper"
PLANET_FILE = AIRCRAFT_DIR / "flat_planet.xml"
_ROTOR_SPIN = (1.0, 1.0, -1.0, -1.0)  # +1 CCW (positive yaw reaction), PX4 quad X numbering
_ROTOR_X = (1.0, -1.0, 1.0, -1.0)  # body FRD x / d
_ROTOR_Y = (1.0, -1.0, -1.0, 1.0)  # body FRD y / d
_CONTACT_K_N_PER_M = 5000.0  # per contact (matches the XML)
N_PER_M_TO_LBF_PER_FPS = M_PER_FT / N_PER_LBF  # (N s/m) -> (lbf s/ft)


class JSBSimError(OSError):
    """JSBSim could not load the aircraft or the planet, or failed to run (an OSError, like a missing file)."""


def aircraft_xml_values(path: Path | None = None) -> dict[str, float]:
    """Mass (kg), inertia (kg m^2), rotor offset ``d`` (m) and contact offset (m) read from an aircraft XML."""
    root = ET.parse(path or AIRCRAFT_DIR / AIRCRAFT_NAME / f"{AIRCRAFT_NAME}.xml").getroot()
    mb = root.find("mass_balance")
    assert mb is not None
    rotor0 = root.find("external_reactions/force[@name='rotor0']/location")
    contact0 = root.find("ground_reactions/contact/location")
    assert rotor0 is not None and contact0 is not None
    return {
        "mass_kg": float(mb.findtext("emptywt", "nan")),
        "inertia_xx_kgm2": float(mb.findtext("ixx", "nan")),
        "inertia_yy_kgm2": float(mb.findtext("iyy", "nan")),
        "inertia_zz_kgm2": float(mb.findtext("izz", "nan")),
        "rotor_offset_m": abs(float(rotor0.findtext("y", "nan"))),
        "contact_below_cg_m": -float(contact0.findtext("z", "nan")),
    }


def _airframe_values(af: QuadAirframe) -> dict[str, float]:
    return {
        "mass_kg": af.mass_kg,
        "inertia_xx_kgm2": af.inertia_xx_kgm2,
        "inertia_yy_kgm2": af.inertia_yy_kgm2,
        "inertia_zz_kgm2": af.inertia_zz_kgm2,
        "rotor_offset_m": af.arm_length_m / math.sqrt(2.0),
        "contact_below_cg_m": af.mass_kg * GRAVITY_MPS2 / (4.0 * _CONTACT_K_N_PER_M),
    }


def _derived_aircraft_dir(af: QuadAirframe) -> Path | None:
    """None if the shipped XML matches the airframe; else a temp dir with a copy carrying its values."""
    want = _airframe_values(af)
    have = aircraft_xml_values()
    if all(abs(want[k] - have[k]) <= 1e-5 * max(1.0, abs(want[k])) for k in want):
        return None
    src = AIRCRAFT_DIR / AIRCRAFT_NAME / f"{AIRCRAFT_NAME}.xml"
    tree = ET.parse(src)
    root = tree.getroot()
    mb = root.find("mass_balance")
    assert mb is not None
    for tag, key in (("emptywt", "mass_kg"), ("ixx", "inertia_xx_kgm2"), ("iyy", "inertia_yy_kgm2")):
        el = mb.find(tag)
        assert el is not None
        el.text = repr(want[key])
    el = mb.find("izz")
    assert el is not None
    el.text = repr(want["inertia_zz_kgm2"])
    d = want["rotor_offset_m"]
    for i in range(4):
        loc = root.find(f"external_reactions/force[@name='rotor{i}']/location")
        assert loc is not None
        # structural frame: x aft (= -x_FRD), y right, z up
        loc.find("x").text = repr(-_ROTOR_X[i] * d)  # type: ignore[union-attr]
        loc.find("y").text = repr(_ROTOR_Y[i] * d)  # type: ignore[union-attr]
    for contact in root.findall("ground_reactions/contact"):
        loc = contact.find("location")
        assert loc is not None
        for axis in ("x", "y"):
            e = loc.find(axis)
            assert e is not None
            e.text = repr(math.copysign(d, float(e.text or "0")))
        z = loc.find("z")
        assert z is not None
        z.text = repr(-want["contact_below_cg_m"])
    out = Path(tempfile.mkdtemp(prefix="perimeter-jsbsim-"))
    (out / AIRCRAFT_NAME).mkdir()
    tree.write(out / AIRCRAFT_NAME / f"{AIRCRAFT_NAME}.xml")
    return out


def _controller_vectors(af: QuadAirframe) -> tuple[np.ndarray, np.ndarray]:
    """The SO(3) gain vector and the shaper limit vector of an airframe (``sim.control`` layouts)."""
    g = gains_vector(
        kp_xy_n_per_m=af.kp_xy_n_per_m,
        kp_z_n_per_m=af.kp_z_n_per_m,
        kv_xy_ns_per_m=af.kv_xy_ns_per_m,
        kv_z_ns_per_m=af.kv_z_ns_per_m,
        kr_xy_nm_per_rad=af.kr_xy_nm_per_rad,
        kr_z_nm_per_rad=af.kr_z_nm_per_rad,
        kw_xy_nms_per_rad=af.kw_xy_nms_per_rad,
        kw_z_nms_per_rad=af.kw_z_nms_per_rad,
        max_tilt_deg=af.max_tilt_deg,
    )
    lim = limits_vector(
        max_speed_xy_mps=af.max_speed_xy_mps,
        max_speed_up_mps=af.max_speed_up_mps,
        max_speed_down_mps=af.max_speed_down_mps,
        max_accel_xy_mps2=af.max_accel_xy_mps2,
        max_accel_z_mps2=af.max_accel_z_mps2,
        max_yaw_rate_radps=af.max_yaw_rate_radps,
        shaper_kpos_xy_per_s=af.shaper_kpos_xy_per_s,
        shaper_kpos_z_per_s=af.shaper_kpos_z_per_s,
        shaper_kvel_per_s=af.shaper_kvel_per_s,
        max_jerk_xy_mps3=af.max_jerk_xy_mps3,
        max_jerk_z_mps3=af.max_jerk_z_mps3,
        max_yaw_accel_radps2=af.max_yaw_accel_radps2,
    )
    return g, lim


def _new_fdm(af: QuadAirframe, dt_s: float) -> Any:
    """Load JSBSim with the project's planet and aircraft (JSBSIM_DEBUG=0 unless the caller set it)."""
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    import jsbsim

    derived = _derived_aircraft_dir(af)
    aircraft_dir = derived or AIRCRAFT_DIR
    try:
        fdm = jsbsim.FGFDMExec(root_dir=str(PKG_DIR))
        fdm.set_debug_level(0)
        if not fdm.load_planet(str(PLANET_FILE), False):
            raise JSBSimError(f"JSBSim load_planet({str(PLANET_FILE)!r}) failed")
        if not fdm.load_model_with_paths(
            AIRCRAFT_NAME, str(aircraft_dir), str(aircraft_dir), str(aircraft_dir)
        ):
            raise JSBSimError(f"JSBSim load_model({AIRCRAFT_NAME!r}) from {str(aircraft_dir)!r} failed")
    finally:
        if derived is not None:
            shutil.rmtree(derived, ignore_errors=True)
    fdm["simulation/gravity-model"] = 0  # spherical GM / r^2 (the planet file has J2 = 0)
    fdm.set_dt(dt_s)
    fdm["aero/quad/drag-xy-lbf_per_fps"] = af.drag_xy_ns_per_m * N_PER_M_TO_LBF_PER_FPS
    fdm["aero/quad/drag-z-lbf_per_fps"] = af.drag_z_ns_per_m * N_PER_M_TO_LBF_PER_FPS
    fdm["aero/quad/drag-rot-lbft_per_radps"] = af.drag_rot_nm_per_radps / NM_PER_LBFT
    fdm["atmosphere/turb-type"] = 0
    return fdm


class JSBSimQuadModel:
    """The quadrotor with JSBSim dynamics under the native SO(3) controller (implements ``VehicleModel``).

    Same constructor arguments, methods, parameter names and ``VehicleState.extra`` keys as
    :class:`sim.models.QuadModel` (``command``, ``set_param``, ``get_params``, ``reference`` and
    ``set_armed`` are QuadModel's own methods, operating on the same shaper/limit arrays), plus ``wind``.
    """

    kind = "quad"
    fdm_name = "jsbsim"

    def __init__(
        self,
        airframe: QuadAirframe,
        physics_hz: float = 1000.0,
        seed: int | None = None,
        wind: WindConfig | None = None,
    ) -> None:
        """Build the JSBSim quad from a validated airframe; ``physics_hz`` in [500, 100000] Hz."""
        if not (math.isfinite(physics_hz) and 500.0 <= physics_hz <= 100000.0):
            raise ValueError(f"physics_hz = {physics_hz!r}: accepted range [500, 100000] Hz for the quad")
        self.airframe = airframe
        self.seed = seed
        self.wind = wind
        self.physics_dt_s = 1.0 / physics_hz
        self.ctrl_every = max(1, round(physics_hz / airframe.control_hz))
        self._p = quad_param_vector(airframe)
        self._g, self._lim = _controller_vectors(airframe)
        self._fdm = _new_fdm(airframe, self.physics_dt_s)
        pm = self._fdm.get_property_manager()

        def node(path: str) -> Any:
            n = pm.get_node(path, False)
            if n is None:
                raise JSBSimError(f"JSBSim property {path!r} not found in the quad_paper aircraft")
            return n

        self._rotor_nodes = [node(f"external_reactions/rotor{i}/magnitude") for i in range(4)]
        self._yaw_node = node("external_reactions/rotor_yaw/magnitude-lbsft")
        self._raw_nodes = [node(p) for p in RAW_PROPERTIES]
        self._vel_nodes = self._raw_nodes[3:6]
        self._wow_node = node("gear/wow")
        self._wind_nodes = [node(f"atmosphere/wind-{a}-fps") for a in ("north", "east", "down")]
        self._total_wind_nodes = [node(f"atmosphere/total-wind-{a}-fps") for a in ("north", "east", "down")]
        self._raw = np.zeros(N_RAW)
        self._kf_lbf = float(self._p[P_KF]) / N_PER_LBF
        self._km_lbft = float(self._p[P_KM]) / NM_PER_LBFT
        self._motor_decay = math.exp(-self.physics_dt_s / airframe.motor_time_constant_s)
        # wind: the 100 Hz grid in physics steps, its field and the gust trigger
        self._wind_every = max(1, round(physics_hz / 100.0))
        self._field = None if wind is None or wind.is_calm else WindField(wind, physics_hz / self._wind_every)
        self._gust_started = False
        if wind is not None and wind.jsbsim_turbulence != "none":
            # JSBSim's own Milspec (Dryden) turbulence: scales with airspeed, near zero at hover
            self._fdm["atmosphere/randomseed"] = wind.seed
            self._fdm["atmosphere/turb-type"] = 3
            w20_fps = preset_w20_mps(wind.jsbsim_turbulence) / M_PER_FT
            self._fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = w20_fps
            self._fdm["atmosphere/turbulence/milspec/severity"] = JSBSIM_SEVERITY[wind.jsbsim_turbulence]
        self._counter = 0
        self._s = np.zeros(N_S)
        self._w_cmd = np.zeros(4)
        self._fm = np.zeros(4)
        self._x = np.zeros(N_X)
        self._acc = np.zeros(3)
        self._armed = False
        self._on_ground = True
        self._touched = True
        self._landed = False
        self._batt_v = airframe.battery_full_v
        self.reset(np.zeros(3), 0.0)

    # ---- shared with QuadModel: its own methods on the same shaper / limit / state arrays ----
    def command(self, ref: MotionRef) -> None:
        """Set the motion target (NED; None = not given): :meth:`sim.models.QuadModel.command`."""
        QuadModel.command(self, ref)  # type: ignore[arg-type]

    def set_param(self, name: str, value: float) -> None:
        """Set a named limit (units in the name): :meth:`sim.models.QuadModel.set_param`."""
        QuadModel.set_param(self, name, value)  # type: ignore[arg-type]

    def get_params(self) -> dict[str, float]:
        """The settable limits with their current values: :meth:`sim.models.QuadModel.get_params`."""
        return QuadModel.get_params(self)  # type: ignore[arg-type]

    def set_armed(self, armed: bool) -> None:
        """Arm (controller active, rotors >= idle) or disarm: :meth:`sim.models.QuadModel.set_armed`."""
        QuadModel.set_armed(self, armed)  # type: ignore[arg-type]

    @property
    def reference(self) -> MotionRef:
        """The shaped reference the SO(3) controller tracks: :attr:`sim.models.QuadModel.reference`."""
        ref: MotionRef = QuadModel.reference.fget(self)  # type: ignore[attr-defined]
        return ref

    # ---- JSBSim I/O ----
    def _read_state(self) -> None:
        raw = self._raw
        for i, n in enumerate(self._raw_nodes):
            raw[i] = n.get_double_value()
        jsbsim_to_native(raw, self._x)

    def _write_rotors(self) -> None:
        w = self._x[X_ROTOR : X_ROTOR + 4]
        kf = self._kf_lbf
        s0 = w[0] * w[0]
        s1 = w[1] * w[1]
        s2 = w[2] * w[2]
        s3 = w[3] * w[3]
        self._rotor_nodes[0].set_double_value(kf * s0)
        self._rotor_nodes[1].set_double_value(kf * s1)
        self._rotor_nodes[2].set_double_value(kf * s2)
        self._rotor_nodes[3].set_double_value(kf * s3)
        self._yaw_node.set_double_value(self._km_lbft * (s0 + s1 - s2 - s3))

    def _update_wind(self) -> None:
        """At a wind-grid boundary: steady + turbulence into JSBSim's wind, start the cosine gust once."""
        field = self._field
        if field is None or self._counter % self._wind_every != 0:
            return
        cfg = field.config
        k = self._counter // self._wind_every
        w = np.array(cfg.steady_ned_mps) + field.turbulence_ned_mps(k)
        for i in range(3):
            self._wind_nodes[i].set_double_value(float(w[i]) / M_PER_FT)
        if not self._gust_started and cfg.gust_duration_s > 0.0 and self.t_s >= cfg.gust_start_s - 1e-12:
            a = np.array(cfg.gust_amplitude_ned_mps)
            mag = float(np.linalg.norm(a))
            if mag > 0.0:
                fdm = self._fdm
                half = 0.5 * cfg.gust_duration_s
                fdm["atmosphere/cosine-gust/startup-duration-sec"] = half
                fdm["atmosphere/cosine-gust/steady-duration-sec"] = 0.0
                fdm["atmosphere/cosine-gust/end-duration-sec"] = half
                fdm["atmosphere/cosine-gust/magnitude-ft_sec"] = mag / M_PER_FT
                fdm["atmosphere/cosine-gust/frame"] = 3  # local NED
                fdm["atmosphere/cosine-gust/X-velocity-ft_sec"] = a[0] / mag
                fdm["atmosphere/cosine-gust/Y-velocity-ft_sec"] = a[1] / mag
                fdm["atmosphere/cosine-gust/Z-velocity-ft_sec"] = a[2] / mag
                fdm["atmosphere/cosine-gust/start"] = 1
            self._gust_started = True

    # ---- VehicleModel ----
    def reset(self, pos_ned_m: np.ndarray, yaw_rad: float = 0.0) -> None:
        """Place the vehicle at rest at ``pos_ned_m`` (m, NED; z <= 0) facing ``yaw_rad`` (rad).

        Same semantics as :meth:`sim.models.QuadModel.reset`: reference and target hold here; sim time
        keeps running; armed in the air, the rotors start at hover speed. JSBSim is re-initialised at the
        matching geodetic position (``run_ic`` with the rotor forces already applied).
        """
        pos = np.asarray(pos_ned_m, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(pos)) or pos[2] > 0.0:
            raise ValueError(f"reset(pos_ned_m={pos!r}): accepted: finite, z_ned <= 0 (ground at 0)")
        charge = self._x[X_CHARGE]
        self._x = initial_state(pos, float(yaw_rad))
        self._x[X_CHARGE] = charge
        airborne = pos[2] < 0.0
        if self._armed and airborne:
            self._x[X_ROTOR : X_ROTOR + 4] = self.airframe.hover_rotor_speed_radps
        self._w_cmd[:] = self._x[X_ROTOR : X_ROTOR + 4]
        lat, lon, h = ned_to_geodetic(pos)
        fdm = self._fdm
        fdm["ic/terrain-elevation-ft"] = 0.0
        fdm["ic/lat-geod-rad"] = lat
        fdm["ic/long-gc-rad"] = lon
        fdm["ic/h-sl-ft"] = h / M_PER_FT
        fdm["ic/phi-rad"] = 0.0
        fdm["ic/theta-rad"] = 0.0
        fdm["ic/psi-true-rad"] = float(yaw_rad) % (2.0 * math.pi)
        for name in ("ic/u-fps", "ic/v-fps", "ic/w-fps", "ic/p-rad_sec", "ic/q-rad_sec", "ic/r-rad_sec"):
            fdm[name] = 0.0
        self._write_rotors()
        if not fdm.run_ic():
            raise JSBSimError(f"JSBSim run_ic() failed at reset(pos_ned_m={pos!r})")
        self._read_state()
        self._acc[:] = 0.0
        self._on_ground = not airborne
        self._touched = self._on_ground
        self._landed = False
        self._batt_v = self.airframe.battery_full_v
        shaper_reset(self._s, self._x[X_POS : X_POS + 3], float(yaw_rad), False)

    @property
    def t_s(self) -> float:
        """Sim time (s): physics steps taken times the physics step."""
        return self._counter * self.physics_dt_s

    @property
    def state(self) -> VehicleState:
        """Ground-truth state at the current sim time (arrays are copies), as :class:`QuadModel` reports it."""
        st = quad_vehicle_state(
            self.t_s,
            self._x,
            self._p,
            acc_ned_mps2=self._acc,
            on_ground=self._on_ground,
            armed=self._armed,
            battery_v=self._batt_v,
        )
        extra = st.extra
        if self.wind is not None:  # JSBSim's total wind: steady + turbulence + cosine gust
            extra["wind_north_mps"] = float(self._total_wind_nodes[0].get_double_value() * M_PER_FT)
            extra["wind_east_mps"] = float(self._total_wind_nodes[1].get_double_value() * M_PER_FT)
            extra["wind_down_mps"] = float(self._total_wind_nodes[2].get_double_value() * M_PER_FT)
        return st

    def _control_tick(self) -> None:
        """One controller tick: shaper, land latch, SO(3) + mixer (the rule of ``sim.models.quad_run``)."""
        s = self._s
        x = self._x
        if self._armed:
            shaper_step(s, self._lim, self.physics_dt_s * self.ctrl_every)
            ground_target = s[F_POS] > 0.5 and s[T_POS + 2] >= 0.0
            on_ref_ground = ground_target or s[S_POS + 2] >= 0.0
            if self._touched and on_ref_ground:
                self._landed = True
            if self._landed and not on_ref_ground:
                self._landed = False  # a target above the ground: take off again
            if self._landed:
                s[S_POS : S_POS + 3] = x[0:3]
                s[S_VEL : S_VEL + 3] = 0.0
                s[S_ACC : S_ACC + 3] = 0.0
                s[S_JERK : S_JERK + 3] = 0.0
                s[S_POS + 2] = 0.0
                s[S_YAW] = yaw_from_quat(x[6], x[7], x[8], x[9])
                s[S_YAW_RATE] = 0.0
                s[S_YAW_ACC] = 0.0
                self._w_cmd[:] = self._p[P_W_MIN]
            elif s[S_POS + 2] >= 0.0:
                s[S_POS + 2] = LAND_PUSH_M
                so3_control(x, s, self._g, self._p, self._fm)
                s[S_POS + 2] = 0.0
                mix(self._fm, self._p, self._w_cmd)
            else:
                so3_control(x, s, self._g, self._p, self._fm)
                mix(self._fm, self._p, self._w_cmd)
        else:
            shaper_reset(s, x[0:3], yaw_from_quat(x[6], x[7], x[8], x[9]), True)
            self._landed = self._on_ground
            self._w_cmd[:] = 0.0
        self._touched = False

    def step(self, dt_s: float) -> None:
        """Advance physics and controllers by ``dt_s`` (s), a whole number of physics steps."""
        n = _steps_for(dt_s, self.physics_dt_s)
        if n == 0:
            return
        x = self._x
        p = self._p
        fdm_run = self._fdm.run
        dt = self.physics_dt_s
        decay = self._motor_decay
        kf = self._kf_lbf
        km = self._km_lbft
        r0, r1, r2, r3 = (nd.set_double_value for nd in self._rotor_nodes)
        set_yaw = self._yaw_node.set_double_value
        get_wow = self._wow_node.get_double_value
        vel_nodes = self._vel_nodes
        ctrl_every = self.ctrl_every
        wind = self._field is not None
        w0, w1, w2, w3 = (float(v) for v in x[X_ROTOR : X_ROTOR + 4])
        touched = self._touched
        wow = self._on_ground
        v0 = [0.0, 0.0, 0.0]
        for i in range(n):
            if self._counter % ctrl_every == 0:
                x[X_ROTOR : X_ROTOR + 4] = (w0, w1, w2, w3)
                if i > 0:
                    self._read_state()
                self._on_ground = wow
                self._touched = touched
                self._control_tick()
                touched = self._touched
                c0, c1, c2, c3 = (float(v) for v in self._w_cmd)
            elif i == 0:
                c0, c1, c2, c3 = (float(v) for v in self._w_cmd)
            if wind:
                self._update_wind()
            self._counter += 1
            # motors: exact first-order lag over the step with w_cmd held, then the rotor forces (lbf)
            w0 = c0 + (w0 - c0) * decay
            w1 = c1 + (w1 - c1) * decay
            w2 = c2 + (w2 - c2) * decay
            w3 = c3 + (w3 - c3) * decay
            s0 = w0 * w0
            s1 = w1 * w1
            s2 = w2 * w2
            s3 = w3 * w3
            r0(kf * s0)
            r1(kf * s1)
            r2(kf * s2)
            r3(kf * s3)
            set_yaw(km * (s0 + s1 - s2 - s3))
            if i == n - 1:
                v0 = [nd.get_double_value() for nd in vel_nodes]
            if not fdm_run():
                raise JSBSimError(f"JSBSim run() failed at t = {self.t_s:.3f} s")
            wow = get_wow() > 0.5
            touched = touched or wow
            x[X_ROTOR] = w0
            x[X_ROTOR + 1] = w1
            x[X_ROTOR + 2] = w2
            x[X_ROTOR + 3] = w3
            self._batt_v = battery_update(x, p, dt)
        self._on_ground = wow
        self._touched = touched
        self._read_state()
        for k in range(3):
            self._acc[k] = (vel_nodes[k].get_double_value() - v0[k]) * M_PER_FT / dt
