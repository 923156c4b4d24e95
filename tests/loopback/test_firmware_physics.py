"""``perimeter-sim --physics-for``: the physics process against stand-ins for the firmware, over real sockets.

The stand-ins speak the firmware's side of each interface exactly as the firmware does (ArduPilot's servo
packets to UDP and one packet per answer; PX4's TCP client answering each HIL_SENSOR with
HIL_ACTUATOR_CONTROLS), so the lockstep rules and the frame conventions are checked on every machine; the
sitl tests (tests/sitl/test_firmware_physics_sitl.py) fly the real firmware.

Conventions, from first principles: more thrust on the CCW rotors (ArduPilot servo 1 and 2, PX4 motor 1
and 2) yaws the nose right (positive body z rate), more on the left rotors rolls right, more on the front
rotors pitches the nose up, more on all climbs (NED z falls, the accelerometer reads more than g up).
"""

from __future__ import annotations

import json
import math
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim.bridge.esc import ArduPilotQuadEsc
from sim.bridge.firmware_params import read_ardupilot_parm
from sim.dynamics.airframe import GRAVITY_MPS2, load_quad_airframe

MISSION = Path(str(files("mission")))
AP_QUAD = str(MISSION / "ardupilot" / "quad_paper.parm")
AP_ROVER = str(MISSION / "ardupilot" / "rover_paper.parm")
PX4_QUAD = str(MISSION / "px4" / "airframes" / "24001_none_perimeter_quad")
QUAD = load_quad_airframe("quad_paper")
HOVER = QUAD.mass_kg * GRAVITY_MPS2 / (4.0 * QUAD.thrust_coeff_n_per_radps2 * QUAD.rotor_speed_max_radps**2)
ESC = ArduPilotQuadEsc.from_params(read_ardupilot_parm(AP_QUAD), QUAD.rotor_speed_min_radps, 1000.0)
HOME = "--home=-35.363261,149.16523,584,0"


def _firmware_port(ready_line: str) -> int:
    return int(ready_line.split("firmware=")[1].split()[0].rsplit(":", 1)[1])


@dataclass
class FakeArduPilot:
    """ArduPilot SITL's side of ``--model JSON``: a servo packet, then one more per answer (a thread)."""

    port: int
    pwm: Callable[[int], list[int]]  # frame count -> 16 PWM values
    replies: list[dict] = field(default_factory=list)
    frame_count: int = 0

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def send_frame(self) -> None:
        pwm = self.pwm(self.frame_count)
        self.sock.sendto(struct.pack("<HHI16H", 18458, 800, self.frame_count, *pwm), ("127.0.0.1", self.port))

    def start(self) -> None:
        self.send_frame()
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
            text = data.decode()
            assert text.startswith("\n{") and text.endswith("}\n") and " " not in text
            self.replies.append(json.loads(text))
            self.frame_count += 1  # the firmware counts the answers it accepted
            self.send_frame()

    def settle(self, answers: int) -> None:
        """Until the thread has taken ``answers`` answers and sent the frame after the last (it is held)."""
        deadline = time.monotonic() + 5.0
        while (len(self.replies) < answers or self.frame_count < answers) and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(0.05)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


def _clock_us(replies: list[dict]) -> list[int]:
    """The firmware's clock after each answer, as SIM_JSON keeps it (uint64 µs, each difference truncated)."""
    out, t, last = [], 0, 0.0
    for r in replies:
        t += int((r["timestamp"] - last) * 1.0e6)
        last = r["timestamp"]
        out.append(t)
    return out


def _pwm_for(fractions: tuple[float, float, float, float]) -> list[int]:
    return [round(ESC.pwm_for_thrust_fraction(f)) for f in fractions] + [1000] * 12


@pytest.fixture
def ardupilot(start_sim, lockstep_link):
    """Factory: (physics process, its clock link, a stand-in firmware flying ``pwm``); stopped at teardown."""
    fakes: list[FakeArduPilot] = []

    def _make(pwm: Callable[[int], list[int]], *args: str, home: str = HOME):
        sp = start_sim("--physics-for", "ardupilot-json", "--lockstep", "--firmware-port", "0", home, *args)
        fake = FakeArduPilot(_firmware_port(sp.ready_line), pwm)
        fakes.append(fake)
        return sp, lockstep_link(sp.port), fake

    try:
        yield _make
    finally:
        for fake in fakes:
            fake.stop()


def test_arducopter_frames_wait_for_the_advance_then_are_answered_once_each(ardupilot) -> None:
    sp, clock, fake = ardupilot(lambda fc: [1000] * 16, "--firmware-params", AP_QUAD)
    assert "physics-for ardupilot-json" in sp.ready_line and "frame_us=1250" in sp.ready_line
    fake.start()
    threading.Event().wait(0.3)
    assert fake.replies == []  # nothing answered before the runner advances: the firmware's clock stands
    msgs = clock.advance(0.1)
    fake.settle(80)
    assert len(fake.replies) == 80  # 0.1 s of 1.25 ms frames, and the 81st held unanswered
    assert _clock_us(fake.replies) == [1250 * k for k in range(1, 81)]
    truth = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert truth and truth[-1].time_boot_ms == 100 and msgs[-1].result_param2 == 100
    # the held frame sent again (the firmware's resend while it waits) is not answered twice
    fake.sock.sendto(
        struct.pack("<HHI16H", 18458, 800, fake.frame_count, *[1000] * 16), ("127.0.0.1", fake.port)
    )
    threading.Event().wait(0.2)
    assert len(fake.replies) == 80
    clock.advance(0.05)
    fake.settle(120)
    assert _clock_us(fake.replies)[-1] == 150_000 and len(fake.replies) == 120
    first = fake.replies[0]
    assert first["position"] == [0, 0, 0] and first["quaternion"] == [1, 0, 0, 0]
    assert first["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -GRAVITY_MPS2])  # at rest: g up the body


def _motion(replies: list[dict], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = replies[-n:]
    gyro = np.array([x["imu"]["gyro"] for x in r])
    accel = np.array([x["imu"]["accel_body"] for x in r])
    pos = np.array([x["position"] for x in r])
    return gyro, accel, pos


def test_arducopter_servo_numbering_and_frames_follow_the_plants_conventions(ardupilot) -> None:
    def pwm(fc: int) -> list[int]:
        up = HOVER + 0.08
        if fc < 800:  # 1 s: all four above hover: climb
            return _pwm_for((up, up, up, up))
        if fc < 880:  # then the CCW pair (servo 1, 2) faster: yaw nose right
            return _pwm_for((up + 0.05, up + 0.05, up - 0.05, up - 0.05))
        if fc < 900:  # the left pair (servo 2 back-left, 3 front-left): roll right
            return _pwm_for((up - 0.02, up + 0.02, up + 0.02, up - 0.02))
        return _pwm_for((up + 0.02, up - 0.02, up + 0.02, up - 0.02))  # the front pair: nose up

    _, clock, fake = ardupilot(pwm, "--firmware-params", AP_QUAD)
    fake.start()
    clock.advance(1.0)
    gyro, accel, pos = _motion(fake.replies, 100)
    assert pos[-1][2] < pos[0][2] < 0.0  # NED: climbing is z falling
    assert np.all(accel[:, 2] < -GRAVITY_MPS2)  # more than g up the body
    clock.advance(0.1)  # 80 yaw frames
    gyro, _, _ = _motion(fake.replies, 10)
    assert np.all(gyro[:, 2] > 0.0) and abs(gyro[-1][0]) < 1e-6 and abs(gyro[-1][1]) < 1e-6
    r0 = gyro[-1][2]
    clock.advance(0.025)  # 20 roll frames
    gyro, _, _ = _motion(fake.replies, 1)
    assert gyro[-1][0] > 0.0 and gyro[-1][2] > r0 - 1.0
    clock.advance(0.025)  # 20 pitch frames
    gyro, _, _ = _motion(fake.replies, 1)
    assert gyro[-1][1] > 0.0


def test_a_restarted_firmware_starts_the_plant_again(ardupilot) -> None:
    up = HOVER + 0.1
    _, clock, fake = ardupilot(lambda fc: _pwm_for((up, up, up, up)), "--firmware-params", AP_QUAD)
    fake.start()
    clock.advance(1.0)
    fake.settle(800)
    assert fake.replies[-1]["position"][2] < -0.05
    fake.frame_count = 0  # the firmware started again: its count starts at 0
    fake.send_frame()
    n = len(fake.replies)
    clock.advance(0.05)
    fake.settle(40)
    restarted = fake.replies[n:]
    assert len(restarted) == 40
    assert _clock_us(restarted)[0] == 1250  # its clock from 0 again (the first answer: one frame)
    assert abs(restarted[0]["position"][2]) < 1e-3  # the plant from its start


def test_arducopter_at_the_home_heading_and_the_rover_on_skid_steering(ardupilot) -> None:
    _, clock, fake = ardupilot(
        lambda fc: [1000] * 16, "--firmware-params", AP_QUAD, home="--home=-35.36,149.16,584,90"
    )
    fake.start()
    clock.advance(0.01)
    q = fake.replies[-1]["quaternion"]
    assert math.degrees(2.0 * math.atan2(q[3], q[0])) == pytest.approx(90.0, abs=1e-4)  # nose east

    def skid(fc: int) -> list[int]:  # SERVO1 ThrottleLeft, SERVO3 ThrottleRight (rover_paper.parm)
        left, right = (2000, 2000) if fc < 200 else (1800, 1200)
        return [left, 1500, right] + [1500] * 13

    sp, clock, rover = ardupilot(skid, "--vehicle", "rover", "--firmware-params", AP_ROVER)
    assert "frame_us=5000" in sp.ready_line
    rover.start()
    clock.advance(1.0)  # 200 frames of 5 ms: full throttle straight ahead, facing north
    p = rover.replies[-1]["position"]
    assert p[0] > 0.3 and abs(p[1]) < 1e-9 and p[2] == 0.0
    clock.advance(0.5)  # left faster than right: turning right, clockwise from above
    assert rover.replies[-1]["imu"]["gyro"][2] > 0.5
    assert rover.replies[-1]["position"][1] > 0.0  # heading swings east


@dataclass
class FakePX4:
    """PX4 SITL's side of simulator_mavlink: a TCP client answering each HIL_SENSOR (a thread)."""

    port: int
    controls: Callable[[int], tuple[list[float], bool]]  # time_usec -> (controls 0..3, armed)
    sensors: list = field(default_factory=list)
    gps: list = field(default_factory=list)
    raw: bytearray = field(default_factory=bytearray)

    def __post_init__(self) -> None:
        self.sock = socket.create_connection(("127.0.0.1", self.port), timeout=5.0)
        self.sock.settimeout(0.05)
        self.mav = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            if not data:
                return
            self.raw += data
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == "HIL_GPS":
                    self.gps.append(m)
                elif m.get_type() == "HIL_SENSOR":
                    self.sensors.append(m)
                    c, armed = self.controls(m.time_usec)
                    msg = mav.MAVLink_hil_actuator_controls_message(
                        m.time_usec, [*c, *([0.0] * 12)], 1 | (128 if armed else 0), 1
                    )
                    self.sock.sendall(msg.pack(self.mav))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


@pytest.fixture
def px4(start_sim, lockstep_link):
    """Factory: (physics process, its clock link, a stand-in PX4); stopped at teardown."""
    fakes: list[FakePX4] = []

    def _make(controls, *args: str):
        sp = start_sim("--physics-for", "px4-hil", "--lockstep", "--firmware-port", "0", HOME, *args)
        clock = lockstep_link(sp.port)
        fake = FakePX4(_firmware_port(sp.ready_line), controls)
        fakes.append(fake)
        return sp, clock, fake

    try:
        yield _make
    finally:
        for fake in fakes:
            fake.stop()


def test_px4_steps_one_to_one_with_seeded_noise_and_the_sensors_it_needs(px4) -> None:
    hover = math.sqrt(HOVER)  # THR_MDL_FAC 1: thrust fraction x^2

    def controls(t_us: int) -> tuple[list[float], bool]:
        if t_us <= 200_000:
            return [0.0] * 4, False
        return [hover + 0.1] * 4, True

    sp, clock, fake = px4(controls, "--firmware-params", PX4_QUAD, "--seed", "3")
    assert "noise=accel=0.02,gyro=0.002,mag=0.001,baro=0.002,gps=0" in sp.ready_line
    clock.advance(0.2)
    assert [s.time_usec for s in fake.sensors] == [4000 * k for k in range(1, 51)]
    baro = [s.time_usec for s in fake.sensors if s.fields_updated & (1 << 9)]
    assert baro == [20_000 * k for k in range(1, 11)] and all(
        s.fields_updated & 0x1FF == 0x1FF for s in fake.sensors
    )
    assert [g.time_usec % 1_000_000_000 for g in fake.gps] == [100_000, 200_000]
    assert fake.gps[0].lat == round(-35.363261e7) and fake.gps[0].fix_type == 3
    acc = np.array([[s.xacc, s.yacc, s.zacc] for s in fake.sensors])
    assert np.allclose(acc.mean(axis=0), [0.0, 0.0, -GRAVITY_MPS2], atol=0.02)  # at rest, noise 0.02 each
    assert 0.01 < acc[:, 0].std() < 0.03  # noisy, so PX4 does not mark the IMU stale
    mag = np.array([[s.xmag, s.ymag, s.zmag] for s in fake.sensors]).mean(axis=0)
    assert mag[0] > 0.2 and mag[2] < -0.2 and abs(mag[1]) < 0.01  # north and up (southern hemisphere)
    clock.advance(1.0)
    zs = [s.zacc for s in fake.sensors[-50:]]
    assert np.mean(zs) < -GRAVITY_MPS2 - 0.5  # armed above hover: climbing
    # the same seed, the same sensors: a second process
    _, clock2, fake2 = px4(controls, "--firmware-params", PX4_QUAD, "--seed", "3")
    clock2.advance(1.2)
    assert [s.get_payload() for s in fake2.sensors] == [s.get_payload() for s in fake.sensors]


def test_px4_motor_numbering_yaws_the_nose_right_for_the_ccw_pair(px4) -> None:
    hover = math.sqrt(HOVER)

    def controls(t_us: int) -> tuple[list[float], bool]:
        if t_us <= 500_000:
            return [hover + 0.1] * 4, True
        return [hover + 0.15, hover + 0.15, hover + 0.05, hover + 0.05], True  # motors 1, 2: CCW

    _, clock, fake = px4(
        controls, "--firmware-params", PX4_QUAD, "--sensor-noise", "accel=0,gyro=0,mag=0,baro=0"
    )
    clock.advance(0.6)
    assert fake.sensors[-1].zgyro > 0.0 and abs(fake.sensors[-1].xgyro) < 1e-6


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--count", "2"], "--count does not apply to --physics-for"),
        (["--vehicle", "quad", "--vehicle", "rover"], "one vehicle"),
        (["--frame-us", "1300", "--physics-hz", "1000"], "a whole number of physics steps"),
        (["--frame-us", "50"], "accepted 100..20000"),
        (["--firmware-params", "/nonexistent.parm"], "cannot read the parameter file"),
        (["--vehicle", "rover"], "SERVOn_FUNCTION 73"),  # ArduPilot's rover without skid outputs
        (["--sensor-noise", "accel=-1"], "--sensor-noise"),
        (["--fdm", "jsbsim", "--vehicle", "rover"], "the rover has one model only"),
    ],
)
def test_bad_physics_arguments_one_line_exit_2(args: list[str], needle: str) -> None:
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "sim", "--physics-for", "ardupilot-json", "--lockstep", "--port", "0",
         "--firmware-port", "0", *args],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr
    assert out.stdout == ""
