"""Real ArduPilot and PX4 firmware on perimeter-sim's physics, in lockstep (PMAV_ARDUPILOT_SITL / PMAV_PX4_SITL).

The frame conventions of each interface, flown by the firmware itself: a hover holds at the thrust the
airframe file says (ArduCopter's servo outputs at the PWM of its hover throttle), a north setpoint goes
north, a yaw setpoint of +90 deg turns the nose east, the rover drives north and turns east; the physics'
truth and the firmware's own estimate agree. And the game repeats: twice the demo on ArduPilot gives the
same result bit for bit, on PX4 within the repeatability target (docs/firmware-physics.md).
"""

from __future__ import annotations

import functools
import math
from importlib.resources import files

import numpy as np
import pytest

from mission.firmware import firmware_airframes
from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.mavwire import mavlink2 as M
from perimeter_mav.runner.demo import run_sitl_game
from perimeter_mav.runner.firmware import PhysicsOptions, VehicleSpec, start_firmware_vehicles, stop_all
from perimeter_mav.runner.session import VehicleSession, run_together, wait_ready
from perimeter_mav.runner.ticker import EventLog, Ticker
from perimeter_mav.runner.timebase import FirmwareLockstepTimebase
from perimeter_mav.scenario import load_scenario
from sim.bridge.esc import ArduPilotQuadEsc
from sim.bridge.firmware_params import read_ardupilot_parm
from sim.dynamics.airframe import GRAVITY_MPS2, load_quad_airframe

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

HOME = (-35.363261, 149.165230, 584.0)
ROVER_HOME = (-35.363100, 149.165230, 584.0)  # 18 m north of the copter
ALT_M = 5.0


def _yaw(q: np.ndarray) -> float:
    w, x, y, z = q.tolist()
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class Flight:
    """A copter and a rover of one stack on perimeter-sim's physics, flown by the runner's own procedures."""

    def __init__(self, stack: str, sitl_dir: str) -> None:
        specs = [
            VehicleSpec("copter", "quad", HOME, sysid=1),
            VehicleSpec("rover", "rover", ROVER_HOME, sysid=2),
        ]
        self.vehicles = start_firmware_vehicles(
            stack,
            sitl_dir,
            specs,
            airframes=firmware_airframes(),
            options=PhysicsOptions(),  # type: ignore[arg-type]
        )
        self.links = [VehicleLink(v.url, name=v.name) for v in self.vehicles]
        self.clocks = [VehicleLink(v.clock_url, name=f"{v.name}-physics") for v in self.vehicles]
        clocks = [v.clock(c) for v, c in zip(self.vehicles, self.clocks, strict=True)]
        self.ticker = Ticker(
            self.links,
            lockstep=True,
            period_s=0.05,
            timebase=functools.partial(FirmwareLockstepTimebase, clocks=clocks),
        )
        self.events = EventLog(lambda: self.ticker.sim_time_s, log=lambda _m: None)
        self.copter = VehicleSession("copter", self.links[0], self.ticker, self.events, is_air=True)
        self.rover = VehicleSession("rover", self.links[1], self.ticker, self.events, is_air=False)
        self.servo_pwm: list[list[int]] = []
        self.links[0].on_message = self._on_copter_message

    def _on_copter_message(self, msg) -> None:
        if msg.get_type() == "SERVO_OUTPUT_RAW":
            self.servo_pwm.append([msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw])

    def close(self) -> None:
        self.ticker.close()
        for link in (*self.links, *self.clocks):
            link.close()
        stop_all(self.vehicles)

    def fly_for(self, seconds: float) -> None:
        end = self.ticker.sim_time_s + seconds
        while self.ticker.sim_time_s < end:
            self.ticker.step()

    def prepare(self) -> None:
        self.ticker.sync()
        for s in (self.copter, self.rover):
            s.connect(timeout_s=60.0)
            s.request_streams(50.0 if s is self.copter else 25.0, attitude=True, origin=True)
        self.copter.link.request_interval(M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 10.0, required=False)
        wait_ready(self.ticker, self.events, [self.copter, self.rover], 120.0)

        def hold(link: VehicleLink):
            here = link.local.pos_ned_m.copy() if link.local is not None else np.zeros(3)
            return functools.partial(link.send_local_setpoint, here, None)

        run_together(
            self.ticker,
            [
                self.copter.prepare(lambda: hold(self.copter.link), ALT_M),
                self.rover.prepare(lambda: hold(self.rover.link), None),
            ],
        )
        if self.copter.profile.takeoff != "command":  # PX4: the takeoff is a setpoint above
            self.ticker.mux.streams["copter"] = functools.partial(
                self.copter.link.send_local_setpoint, np.array([0.0, 0.0, -ALT_M]), None
            )
        self.fly_for(12.0)


def _check_conventions(flight: Flight, *, ardupilot: bool) -> None:
    copter, rover = flight.copter.link, flight.rover.link
    copter_truth, rover_truth = flight.clocks
    mux = flight.ticker.mux
    # a hover holds
    mux.streams["copter"] = functools.partial(
        copter.send_local_setpoint, np.array([0.0, 0.0, -ALT_M]), None, 0.0
    )
    mux.streams["rover"] = functools.partial(rover.send_local_setpoint, rover.local.pos_ned_m.copy(), None)
    flight.fly_for(5.0)
    z0 = copter_truth.local.pos_ned_m[2]
    flight.servo_pwm.clear()
    flight.fly_for(3.0)
    assert abs(copter_truth.local.pos_ned_m[2] - z0) < 0.1 and abs(z0 + ALT_M) < 0.3
    if ardupilot:  # the firmware holds the PWM of its hover throttle, the plant's m g / (4 k_f w_max^2)
        af = load_quad_airframe("quad_paper")
        esc = ArduPilotQuadEsc.from_params(
            read_ardupilot_parm(firmware_airframes().ardupilot_quad), 100.0, 1000.0
        )
        hover = af.mass_kg * GRAVITY_MPS2 / (4.0 * af.thrust_coeff_n_per_radps2 * af.rotor_speed_max_radps**2)
        assert flight.servo_pwm, "no SERVO_OUTPUT_RAW"
        assert np.mean(flight.servo_pwm) == pytest.approx(esc.pwm_for_thrust_fraction(hover), abs=15.0)
    # a north setpoint goes north (and the rover drives north), truth and estimate agreeing
    mux.streams["copter"] = functools.partial(
        copter.send_local_setpoint, np.array([5.0, 0.0, -ALT_M]), None, 0.0
    )
    rover_goal = rover.local.pos_ned_m + np.array([5.0, 0.0, 0.0])
    mux.streams["rover"] = functools.partial(rover.send_local_setpoint, rover_goal, None)
    flight.fly_for(12.0)
    c, r = copter_truth.local.pos_ned_m, rover_truth.local.pos_ned_m
    assert c[0] == pytest.approx(5.0, abs=0.3) and abs(c[1]) < 0.3
    assert r[0] > 4.0 and abs(r[1]) < 0.6
    assert np.linalg.norm(copter.local.pos_ned_m - c) < 0.3  # the firmware's origin is the physics' home
    # a yaw of +90 deg turns the nose east (positive yaw: clockwise from above), as the rover's turn east
    mux.streams["copter"] = functools.partial(
        copter.send_local_setpoint, np.array([5.0, 0.0, -ALT_M]), None, math.pi / 2
    )
    mux.streams["rover"] = functools.partial(
        rover.send_local_setpoint, rover.local.pos_ned_m + np.array([0.0, 5.0, 0.0]), None
    )
    flight.fly_for(10.0)
    assert math.degrees(_yaw(copter.attitude_q)) == pytest.approx(90.0, abs=5.0)
    clock_q = flight.clocks[0]
    assert clock_q.attitude_q is not None and math.degrees(_yaw(clock_q.attitude_q)) == pytest.approx(
        90.0, abs=5.0
    )
    assert rover_truth.local.pos_ned_m[1] > r[1] + 2.0  # went east


def test_ardupilot_conventions_on_perimeter_sim(ardupilot_build) -> None:
    flight = Flight("ardupilot", str(ardupilot_build.root))
    try:
        flight.prepare()
        _check_conventions(flight, ardupilot=True)
    finally:
        flight.close()


def test_px4_conventions_on_perimeter_sim(px4_build) -> None:
    flight = Flight("px4", str(px4_build.root))
    try:
        flight.prepare()
        _check_conventions(flight, ardupilot=False)
    finally:
        flight.close()


def _demo(stack: str, sitl_dir: str) -> dict:
    s = load_scenario(str(files("mission") / "demo.toml"))
    observe = "truth" if stack == "px4" else "firmware"
    result = run_sitl_game(
        s, autopilot=stack, sitl_dir=sitl_dir, physics=PhysicsOptions(observe=observe),  # type: ignore[arg-type]
        airframes=firmware_airframes(), log=lambda _m: None,
    ).to_json()  # fmt: skip
    assert result.get("error") is None, result.get("error")
    assert result["lockstep"] and result["winner"] == "intruder"
    return result


def test_the_demo_on_ardupilot_repeats_bit_for_bit(ardupilot_build) -> None:
    first, second = (_demo("ardupilot", str(ardupilot_build.root)) for _ in range(2))
    assert first["l_d_over_R"] == second["l_d_over_R"]
    assert first["t_final_s"] == second["t_final_s"]


def test_the_demo_on_px4_repeats_within_the_target(px4_build) -> None:
    first, second = (_demo("px4", str(px4_build.root)) for _ in range(2))
    assert abs(first["l_d_over_R"] - second["l_d_over_R"]) <= 0.005
