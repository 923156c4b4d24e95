"""perimeter-sim as someone else's physics (sim/bridge): the codecs, the motor maps, the sensors, the airframes.

Math against independent computation: SIM_JSON's truncating clock emulated as its C code does it; the ESC
map against ArduPilot's forward thrust model; the specific force and the magnetic field against rotation
matrices; and the project's firmware parameter files against the plant's airframe (the hover throttle from
mass and k_f, the motor geometry from the arm length and k_m / k_f, the rover's wheels from its limits).
"""

from __future__ import annotations

import json
import math
import struct
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from sim.bridge.ardupilot_json import json_reply, parse_servo
from sim.bridge.esc import ArduPilotQuadEsc, EscError, Px4QuadEsc, SkidSteer, ardupilot_rover_channels
from sim.bridge.firmware_params import FirmwareParamsError, read_ardupilot_parm, read_px4_airframe
from sim.bridge.plants import make_firmware_plant
from sim.bridge.sensors import (
    GRAVITY_MPS2,
    MagneticField,
    NoiseSource,
    SensorNoise,
    body_from_ned,
    isa_pressure_hpa,
)
from sim.dynamics.airframe import load_quad_airframe, load_rover_airframe
from sim.dynamics.quadrotor import ROTOR_SPIN, ROTOR_X, ROTOR_Y
from sim.rotation import rot_of_quat_wxyz

MISSION = Path(str(files("mission")))
AP_QUAD = MISSION / "ardupilot" / "quad_paper.parm"
AP_ROVER = MISSION / "ardupilot" / "rover_paper.parm"
PX4_QUAD = MISSION / "px4" / "airframes" / "24001_none_perimeter_quad"
PX4_ROVER = MISSION / "px4" / "airframes" / "24002_none_perimeter_rover"
QUAD = load_quad_airframe("quad_paper")
ROVER = load_rover_airframe("rover_default")
HOVER_FRACTION = (
    QUAD.mass_kg * GRAVITY_MPS2 / (4.0 * QUAD.thrust_coeff_n_per_radps2 * QUAD.rotor_speed_max_radps**2)
)


# ----------------------------------------------------------------------------- ArduPilot JSON codec
def test_a_servo_packet_is_read_and_anything_else_is_not() -> None:
    pwm = [1500 + i for i in range(16)]
    frame = parse_servo(struct.pack("<HHI16H", 18458, 1200, 7, *pwm))
    assert frame is not None and frame.frame_count == 7 and list(frame.pwm_us) == pwm
    frame32 = parse_servo(struct.pack("<HHI32H", 29569, 1200, 8, *range(32)))
    assert frame32 is not None and frame32.frame_count == 8 and len(frame32.pwm_us) == 32
    assert parse_servo(struct.pack("<HHI16H", 18457, 1200, 7, *pwm)) is None  # wrong magic
    assert parse_servo(struct.pack("<HHI16H", 18458, 1200, 7, *pwm)[:-1]) is None  # wrong length
    assert parse_servo(b"") is None


def test_the_json_reply_is_what_sim_json_parses() -> None:
    gyro, accel = [0.1, -0.2, 0.3], [0.01, -0.02, -9.80665]
    pos, vel, quat = [1.0 / 3.0, -2.0 / 3.0, -5.5], [0.25, -0.5, 0.125], [0.9, 0.1, -0.2, 0.3]
    text = json_reply(12.3456789012345, gyro, accel, pos, vel, quat).decode()
    # framed by newlines (the parser reads between the last two), no space after a colon or comma (its
    # sscanf("[%f, %f, %f]") right after '"key":' fails on a space before the bracket)
    assert text.startswith("\n{") and text.endswith("}\n")
    assert " " not in text
    d = json.loads(text)
    assert d["timestamp"] == 12.3456789012345
    assert d["position"] == pos  # doubles: 17 significant digits, exact
    for key, want in (("gyro", gyro), ("accel_body", accel)):
        assert np.array_equal(np.float32(d["imu"][key]), np.float32(want))  # floats: exact as float32
    assert np.array_equal(np.float32(d["velocity"]), np.float32(vel))
    assert np.array_equal(np.float32(d["quaternion"]), np.float32(quat))


@pytest.mark.parametrize("frame_us", [1000, 1250, 2500, 5000])
def test_the_timestamps_advance_the_truncating_clock_by_exactly_one_frame(frame_us: int) -> None:
    """SIM_JSON: ``time_now_us += (ts - last_ts) * 1e6`` into a uint64, every addition truncated."""
    n = 200_000
    k = np.arange(1, n + 1, dtype=np.float64)
    stamps = np.array([float(f"{v:.17g}") for v in k * (frame_us + 0.5) * 1e-6])  # as the text carries them
    diffs = np.diff(np.concatenate(([0.0], stamps))) * 1.0e6
    clock = np.cumsum(np.floor(diffs).astype(np.int64))
    assert np.array_equal(clock, np.arange(1, n + 1, dtype=np.int64) * frame_us)
    # while stamps k * dt fall behind: the reason for the half microsecond
    plain = np.diff(np.concatenate(([0.0], k * frame_us * 1e-6))) * 1.0e6
    assert np.cumsum(np.floor(plain).astype(np.int64))[-1] < n * frame_us


# ----------------------------------------------------------------------------- motor maps
@pytest.mark.parametrize("expo", [0.0, 0.65, 1.0])
def test_the_arducopter_esc_map_inverts_the_firmwares_thrust_model(expo: float) -> None:
    params = {
        "MOT_PWM_MIN": 1000,
        "MOT_PWM_MAX": 2000,
        "MOT_SPIN_MIN": 0.15,
        "MOT_SPIN_MAX": 0.95,
        "MOT_THST_EXPO": expo,
    }
    esc = ArduPilotQuadEsc.from_params(params, QUAD.rotor_speed_min_radps, QUAD.rotor_speed_max_radps)
    w_max = QUAD.rotor_speed_max_radps
    for t in np.linspace(0.05, 1.0, 40):
        # ArduPilot's forward model (AP_Motors_Thrust_Linearization): thrust fraction t -> PWM
        r = (
            t
            if expo == 0.0
            else ((expo - 1.0) + math.sqrt((1.0 - expo) ** 2 + 4.0 * expo * t)) / (2.0 * expo)
        )
        pwm = 1000.0 + 1000.0 * (0.15 + 0.8 * r)
        w = esc.rotor_cmd([pwm] * 4)
        assert all(wi == w[0] for wi in w)
        assert (w[0] / w_max) ** 2 == pytest.approx(t, abs=1e-12)  # the plant's thrust fraction k_f w^2
    assert esc.rotor_cmd([1000, 900, 0, 1000]) == [0.0] * 4  # at or below PWM_MIN (disarmed): stopped
    assert esc.rotor_cmd([1001] * 4) == [QUAD.rotor_speed_min_radps] * 4  # spinning: never below idle
    assert esc.rotor_cmd([2100] * 4) == [w_max] * 4


def test_the_hover_pwm_is_what_the_firmware_sends_for_its_hover_throttle() -> None:
    params = read_ardupilot_parm(AP_QUAD)
    esc = ArduPilotQuadEsc.from_params(params, QUAD.rotor_speed_min_radps, QUAD.rotor_speed_max_radps)
    pwm = esc.pwm_for_thrust_fraction(HOVER_FRACTION)
    assert pwm == pytest.approx(1000.0 + 1000.0 * (0.15 + 0.8 * math.sqrt(HOVER_FRACTION)))
    w = esc.rotor_cmd([pwm] * 4)
    assert 4.0 * QUAD.thrust_coeff_n_per_radps2 * w[0] ** 2 == pytest.approx(QUAD.mass_kg * GRAVITY_MPS2)


def test_bad_esc_constants_are_named() -> None:
    with pytest.raises(EscError, match="MOT_SPIN_MAX"):
        ArduPilotQuadEsc.from_params({"MOT_SPIN_MAX": 1.5}, 100.0, 1000.0)
    with pytest.raises(EscError, match="MIN < MAX"):
        ArduPilotQuadEsc.from_params({"MOT_PWM_MIN": 1900, "MOT_PWM_MAX": 1100}, 100.0, 1000.0)
    with pytest.raises(EscError, match="THR_MDL_FAC"):
        Px4QuadEsc.from_params({"THR_MDL_FAC": -0.1}, 100.0, 1000.0)


@pytest.mark.parametrize("f", [0.0, 0.3, 1.0])
def test_the_px4_esc_map_inverts_the_thrust_model_factor(f: float) -> None:
    esc = Px4QuadEsc(f, QUAD.rotor_speed_min_radps, QUAD.rotor_speed_max_radps)
    for x in np.linspace(0.2, 1.0, 17):
        w = esc.rotor_cmd([x] * 4, armed=True)
        assert (w[0] / QUAD.rotor_speed_max_radps) ** 2 == pytest.approx(f * x * x + (1.0 - f) * x, abs=1e-12)
    assert esc.rotor_cmd([0.7] * 4, armed=False) == [0.0] * 4
    assert esc.rotor_cmd([0.0] * 4, armed=True) == [QUAD.rotor_speed_min_radps] * 4


def test_the_skid_steer_drives_straight_and_turns_right_for_positive_steering() -> None:
    skid = SkidSteer(2.0, 2.0 * 2.0 / 1.5)
    assert skid.command(1.0, 1.0) == (2.0, 0.0)
    assert skid.command(-0.5, -0.5) == (-1.0, 0.0)
    v, r = skid.command(1.0, -1.0)  # left forward, right back: clockwise from above, positive NED yaw rate
    assert v == 0.0 and r == pytest.approx(1.5)
    assert skid.command(5.0, -5.0) == skid.command(1.0, -1.0)  # throttles clamp at +-1
    assert SkidSteer.pwm_throttle(2000) == 1.0 and SkidSteer.pwm_throttle(1500) == 0.0
    assert SkidSteer.pwm_throttle(0) == 0.0  # "no PWM" on an output


def test_the_rover_parm_names_its_skid_outputs_and_anything_else_is_refused() -> None:
    assert ardupilot_rover_channels(read_ardupilot_parm(AP_ROVER)) == (0, 2)
    with pytest.raises(EscError, match="SERVOn_FUNCTION 73"):
        ardupilot_rover_channels({"SERVO1_FUNCTION": 26, "SERVO3_FUNCTION": 70})


# ----------------------------------------------------------------------------- the project's airframe files
def test_the_arducopter_parameters_match_the_plant() -> None:
    p = read_ardupilot_parm(AP_QUAD)
    assert (p["FRAME_CLASS"], p["FRAME_TYPE"]) == (1, 1)  # quad X: servo i+1 = the plant's rotor i
    assert p["MOT_THST_HOVER"] == pytest.approx(HOVER_FRACTION, abs=1e-3)
    assert p["MOT_THST_EXPO"] == 1.0  # rotor speed linear in the command: thrust k_f w^2 = its square
    assert (p["MOT_HOVER_LEARN"], p["MOT_BAT_VOLT_MAX"], p["LOG_BACKEND_TYPE"]) == (0, 0, 0)


def test_the_px4_quad_airframe_matches_the_plant() -> None:
    p = read_px4_airframe(PX4_QUAD)
    d = QUAD.arm_length_m / math.sqrt(2.0)
    km_over_kf = QUAD.drag_torque_coeff_nm_per_radps2 / QUAD.thrust_coeff_n_per_radps2
    assert p["CA_ROTOR_COUNT"] == 4
    for i in range(4):
        assert p[f"CA_ROTOR{i}_PX"] == pytest.approx(ROTOR_X[i] * d, abs=1e-4)
        assert p[f"CA_ROTOR{i}_PY"] == pytest.approx(ROTOR_Y[i] * d, abs=1e-4)
        assert p[f"CA_ROTOR{i}_KM"] == pytest.approx(ROTOR_SPIN[i] * km_over_kf, abs=1e-4)  # + = CCW
        assert p[f"CA_ROTOR{i}_CT"] == pytest.approx(
            QUAD.thrust_coeff_n_per_radps2 * QUAD.rotor_speed_max_radps**2
        )
        assert p[f"PWM_MAIN_FUNC{i + 1}"] == 101 + i
    assert p["MPC_THR_HOVER"] == pytest.approx(HOVER_FRACTION, abs=1e-3)
    assert p["THR_MDL_FAC"] == 1.0
    assert (p["EKF2_DECL_TYPE"], p["EKF2_MAG_DECL"]) == (0, 0.0)  # the physics' field: no declination


def test_the_rover_files_match_the_unicycle() -> None:
    v_full, omega = ROVER.max_speed_mps, ROVER.max_yaw_rate_radps
    ap = read_ardupilot_parm(AP_ROVER)
    assert ap["CRUISE_THROTTLE"] == pytest.approx(100.0 * ap["CRUISE_SPEED"] / v_full)
    assert ap["ATC_STR_RAT_FF"] == pytest.approx(1.0 / omega, abs=1e-3)
    assert ap["ATC_STR_RAT_MAX"] == pytest.approx(math.degrees(omega), abs=0.5)
    px4 = read_px4_airframe(PX4_ROVER)
    assert px4["RO_MAX_THR_SPEED"] == v_full
    assert px4["RD_WHEEL_TRACK"] == pytest.approx(2.0 * v_full / omega, abs=1e-3)
    assert (px4["PWM_MAIN_FUNC1"], px4["PWM_MAIN_FUNC2"]) == (101, 102)


def test_bad_parameter_files_name_the_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.parm"
    bad.write_text("FRAME_CLASS 1\nMOT_SPIN_MIN fast\n")
    with pytest.raises(FirmwareParamsError, match=r"bad.parm:2: MOT_SPIN_MIN = 'fast'"):
        read_ardupilot_parm(bad)
    bad.write_text("FRAME_CLASS\n")
    with pytest.raises(FirmwareParamsError, match=r"bad.parm:1: .*accepted 'NAME VALUE'"):
        read_ardupilot_parm(bad)
    with pytest.raises(FirmwareParamsError, match="cannot read"):
        read_ardupilot_parm(tmp_path / "missing.parm")
    airframe = tmp_path / "1_x"
    airframe.write_text("param set-default THR_MDL_FAC nan\n")
    with pytest.raises(FirmwareParamsError, match="finite"):
        read_px4_airframe(airframe)


# ----------------------------------------------------------------------------- sensors
def test_the_specific_force_at_rest_is_minus_g_up_the_body_whatever_the_heading() -> None:
    for yaw in (0.0, 1.0, -2.5):
        plant = make_firmware_plant("quad", airframe=None, physics_hz=1000.0, yaw_rad=yaw)
        plant.advance(0.01)  # on the ground, rotors stopped
        k = plant.kinematics()
        q = (k[6], k[7], k[8], k[9])
        f = body_from_ned(q, (k[13], k[14], k[15] - GRAVITY_MPS2))
        assert f == pytest.approx([0.0, 0.0, -GRAVITY_MPS2], abs=1e-9)


def test_body_from_ned_is_the_transposed_rotation() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        want = rot_of_quat_wxyz(q).T @ v
        assert body_from_ned(tuple(q.tolist()), tuple(v.tolist())) == pytest.approx(want.tolist(), abs=1e-12)


def test_the_dipole_field() -> None:
    m = MagneticField.dipole(-35.363261)
    h = math.hypot(m.north_gauss, m.east_gauss)
    assert math.degrees(math.atan2(m.down_gauss, h)) == pytest.approx(
        math.degrees(math.atan(2.0 * math.tan(math.radians(-35.363261))))
    )  # southern hemisphere: the field points up
    assert m.down_gauss < 0 and m.east_gauss == pytest.approx(0.0, abs=1e-15)
    assert math.hypot(h, m.down_gauss) == pytest.approx(
        0.3 * math.sqrt(1 + 3 * math.sin(math.radians(35.363261)) ** 2)
    )
    # nose east (yaw +90 deg): the northward field is on the body's left (-y)
    c = math.cos(math.pi / 4)
    bx, by, bz = m.body((c, 0.0, 0.0, c))
    assert (bx, by, bz) == pytest.approx((0.0, -m.north_gauss, m.down_gauss), abs=1e-12)
    declined = MagneticField.dipole(47.0, declination_deg=10.0)
    assert math.degrees(math.atan2(declined.east_gauss, declined.north_gauss)) == pytest.approx(10.0)


def test_pressure_falls_with_altitude_as_the_isa_says() -> None:
    assert isa_pressure_hpa(0.0) == pytest.approx(1013.25)
    assert isa_pressure_hpa(1000.0) == pytest.approx(898.75, abs=0.1)


def test_noise_is_seeded_and_named() -> None:
    a, b = NoiseSource(SensorNoise(gyro_radps=0.01), 7), NoiseSource(SensorNoise(gyro_radps=0.01), 7)
    assert a.add([0.0, 0.0, 0.0], 0.01) == b.add([0.0, 0.0, 0.0], 0.01)
    assert a.add([1.0], 0.0) == [1.0]
    n = SensorNoise.parse("accel=0.02, gyro=0.002", SensorNoise(baro_hpa=0.5))
    assert (n.accel_mps2, n.gyro_radps, n.baro_hpa, n.mag_gauss) == (0.02, 0.002, 0.5, 0.0)
    assert SensorNoise.parse(n.describe()) == n
    with pytest.raises(ValueError, match="accepted accel=STD"):
        SensorNoise.parse("speed=1")
    with pytest.raises(ValueError, match=">= 0"):
        SensorNoise.parse("gyro=-1")
