"""PX4 SITL's simulator interface (``simulator_mavlink``), physics side, in lockstep.

PX4 (started without ``PX4_SIMULATOR=sihsim``, on an airframe that runs ``px4-rc.mavlinksim``) connects as
a TCP client to 4560 + N, where the physics listens. The physics sends HIL_SENSOR every step (IMU and
magnetometer; barometer at 50 Hz) and HIL_GPS at 10 Hz; PX4 sets its clock to each HIL_SENSOR's
``time_usec``, runs every module due by then and answers one HIL_ACTUATOR_CONTROLS stamped with that time
(``mode`` bit 128: armed; ``controls``: motor outputs, [0, 1] for a multicopter's motors, [-1, 1] for a
rover's reversible wheels). So the physics drives PX4's clock, 4 ms at a time.

A step (:meth:`Px4HilBridge.advance_to`): the plant runs one step under the controls last received, then
the sensors of its new state go out stamped with the new time, then the bridge waits for the controls of
that time: PX4 sends them once every module of the step has run (``px4_lockstep_wait_for_components``), so
their arrival is the step's end. A multicopter's control allocator publishes every step, armed or not; a
rover's controller only while armed, once per run of its 100 Hz loop (so a rover steps 10 ms at a time,
one run per step). Where no controls are due (a multicopter before PX4's modules run, its first 8-10 steps;
a rover while disarmed) a step waits ``BOOT_WAIT_S`` / ``IDLE_WAIT_S`` of wall time for them and carries on:
the one place where the lockstep is not strict (docs/firmware-physics.md, "Where it is not bit for bit").
Where they are due, the bridge waits for them (``STEP_TIMEOUT_S``, then the firmware is lost). Lockstep:
after the target time the bridge sends nothing until the runner advances again; PX4 waits in simulated time.

Sensors (docs/firmware-physics.md, "Sensors"): PX4 passes them through (IMU 0 quantised to 4.8e-3 m/s^2 and
1.07e-3 rad/s) and marks a sensor stale after 100 exactly equal readings, so the default noise is small and
seeded, above one quantisation step; GPS exact unless asked; magnetic field the dipole of
:mod:`~sim.bridge.sensors` with the declination the airframe tells the estimator (``EKF2_MAG_DECL``).
"""

from __future__ import annotations

import math
import select
import socket
import sys
import time
from collections.abc import Callable, Mapping

from perimeter_mav.geo import GeoOrigin
from perimeter_mav.mavcodec import FastMAVLink
from perimeter_mav.mavcodec import pack as pack_frame
from perimeter_mav.mavwire import mavlink2 as mav
from sim.bridge.errors import FirmwareLostError
from sim.bridge.esc import Px4QuadEsc, SkidSteer
from sim.bridge.plants import QuadFirmwarePlant, RoverFirmwarePlant
from sim.bridge.sensors import (
    MagneticField,
    NoiseSource,
    isa_pressure_hpa,
    isa_temperature_c,
    specific_force_frd,
)

__all__ = ["HIL_BASE_PORT", "Px4HilBridge"]

HIL_BASE_PORT = 4560  # simulator_mavlink start -c 4560 + N
BOOT_WAIT_S = 0.05  # a multicopter before PX4's first controls: how long a step waits for them (wall clock)
IDLE_WAIT_S = 0.002  # a disarmed rover (no controls due): how long a step gives PX4's modules (wall clock)
STEP_TIMEOUT_S = 10.0  # controls due and not there this long: the firmware is lost
ACCEPT_TIMEOUT_S = 30.0  # PX4 connects about 0.7 s after it starts
BARO_PERIOD_US = 20_000  # 50 Hz
GPS_PERIOD_US = 100_000  # 10 Hz
GPS_EPOCH_US = 1_700_000_000_000_000  # the GPS clock's UTC at sim time 0 (fixed: runs repeat)
IMU_FIELDS = 0x1FF  # accel, gyro, mag (x, y, z each)
BARO_FIELDS = (1 << 9) | (1 << 11) | (1 << 12)  # abs pressure, pressure altitude, temperature


class ControlMap:
    """What HIL_ACTUATOR_CONTROLS command the plant: rotor speeds (quad) or speed and turn rate (rover)."""

    def __init__(self, plant: QuadFirmwarePlant | RoverFirmwarePlant, params: Mapping[str, float]) -> None:
        """ESC from the airframe's THR_MDL_FAC; the rover's wheels from RO_MAX_THR_SPEED / RD_WHEEL_TRACK."""
        self.apply: Callable[[list[float], bool], None]
        if isinstance(plant, QuadFirmwarePlant):
            af = plant.airframe
            esc = Px4QuadEsc.from_params(params, af.rotor_speed_min_radps, af.rotor_speed_max_radps)
            self.apply = lambda controls, armed: plant.hold(esc.rotor_cmd(controls, armed))
        else:
            raf = plant.airframe
            speed = params.get("RO_MAX_THR_SPEED", raf.max_speed_mps)
            skid = SkidSteer(speed, params.get("RD_WHEEL_TRACK", 2.0 * speed / raf.max_yaw_rate_radps))
            # PWM_MAIN_FUNC1 101 = the right motor, PWM_MAIN_FUNC2 102 = the left (differential rover)
            self.apply = lambda c, armed: plant.hold(*skid.command(c[1], c[0]) if armed else (0.0, 0.0))


class Px4HilBridge:
    """The plant behind PX4's simulator interface, in lockstep (see the module docstring)."""

    def __init__(
        self,
        plant: QuadFirmwarePlant | RoverFirmwarePlant,
        params: Mapping[str, float],
        *,
        bind: tuple[str, int],
        home: GeoOrigin,
        step_us: int,
        noise: NoiseSource,
        log: Callable[[str], None] = lambda text: print(text, file=sys.stderr, flush=True),
    ) -> None:
        """Listen on ``bind`` (TCP); steps of ``step_us`` µs (a whole number of physics steps)."""
        self.plant = plant
        self.control_map = ControlMap(plant, params)
        #: a multicopter's controls come every step once PX4 runs; a rover's only while it is armed
        self.controls_when_disarmed = isinstance(plant, QuadFirmwarePlant)
        self.home = home
        self.step_us = int(step_us)
        self.baro_every = max(1, round(BARO_PERIOD_US / self.step_us))
        self.gps_every = max(1, round(GPS_PERIOD_US / self.step_us))
        self.noise = noise
        self.log = log
        self.mag = MagneticField.dipole(home.lat_deg, params.get("EKF2_MAG_DECL", 0.0))
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.listener.bind(bind)
            self.listener.listen(1)
        except OSError:
            self.listener.close()
            raise
        self.listener.setblocking(False)
        self.address: tuple[str, int] = self.listener.getsockname()
        self.conn: socket.socket | None = None
        self._poll = select.poll()  # PX4's connection once it is there: one system call per wait
        self.parser = FastMAVLink(None, srcSystem=1, srcComponent=mav.MAV_COMP_ID_SYSTEM_CONTROL)
        self.parser.robust_parsing = True
        self.encoder = mav.MAVLink(None, srcSystem=1, srcComponent=mav.MAV_COMP_ID_SYSTEM_CONTROL)
        self.steps = 0
        self.controls: list[float] = [0.0] * 16
        self.controls_us = -1  # time_usec of the newest controls
        self.armed = False
        self.unanswered_steps = 0  # steps whose controls were not due and did not come
        self.bad = 0

    @property
    def t_us(self) -> int:
        """PX4's clock (µs): steps sent times the step."""
        return self.steps * self.step_us

    def fileno(self) -> int:
        """PX4's connection once it is there, else the listener (for the process's selector)."""
        return (self.conn or self.listener).fileno()

    def drain(self) -> None:
        """Accept PX4's connection, or take what it sent (non-blocking)."""
        if self.conn is None:
            self._accept(block=False)
            return
        self._read(0.0)

    def _accept(self, *, block: bool) -> None:
        try:
            if block:
                self.listener.settimeout(ACCEPT_TIMEOUT_S)
            conn, _ = self.listener.accept()
        except (BlockingIOError, TimeoutError):
            if block:
                raise FirmwareLostError(
                    f"PX4 did not connect to tcp {self.address[0]}:{self.address[1]} within {ACCEPT_TIMEOUT_S:g} s"
                ) from None
            return
        finally:
            self.listener.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setblocking(False)
        self.conn = conn
        self._poll.register(conn, select.POLLIN)

    def _read(self, timeout_s: float) -> bool:
        """Read what PX4 sent, waiting up to ``timeout_s``; True if anything came (False: nothing or closed)."""
        conn = self.conn
        assert conn is not None
        if timeout_s > 0 and not self._poll.poll(max(1, math.ceil(timeout_s * 1000.0))):  # ms
            return False
        try:
            data = conn.recv(65536)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError as exc:
            raise FirmwareLostError(f"PX4's simulator connection failed: {exc}") from None
        if not data:
            raise FirmwareLostError("PX4 closed its simulator connection (it exited)")
        for msg in self.parser.parse_buffer(data) or []:
            if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                self.controls = list(msg.controls)
                self.controls_us = int(msg.time_usec)
                self.armed = bool(msg.mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            elif msg.get_type() == "BAD_DATA":
                self.bad += 1
        return True

    def advance_to(self, t_target_us: int) -> None:
        """Step until PX4's clock has reached ``t_target_us`` (whole steps); then send nothing further."""
        if self.t_us + self.step_us > t_target_us:
            return
        if self.conn is None:
            self._accept(block=True)
        dt_s = self.step_us * 1e-6
        while self.t_us + self.step_us <= t_target_us:
            self.control_map.apply(self.controls, self.armed)
            self.plant.advance(dt_s)
            self.steps += 1
            self._send_sensors()
            self._await_controls()

    def _await_controls(self) -> None:
        t_us = self.t_us
        if self.controls_when_disarmed:
            due = self.controls_us >= 0  # after PX4's modules have started
            wait_s = STEP_TIMEOUT_S if due else BOOT_WAIT_S
        else:
            due = self.armed
            wait_s = STEP_TIMEOUT_S if due else IDLE_WAIT_S
        deadline = time.monotonic() + wait_s
        while self.controls_us < t_us:
            left = deadline - time.monotonic()
            if left <= 0:
                if due:
                    raise FirmwareLostError(
                        f"PX4 sent no HIL_ACTUATOR_CONTROLS for {t_us / 1e6:.3f} s within {STEP_TIMEOUT_S:g} s"
                    )
                self.unanswered_steps += 1
                return
            self._read(left)

    def _send_sensors(self) -> None:
        st = self.plant.state
        noise, n = self.noise, self.noise.noise
        q = st.quat_wxyz.tolist()
        qt = (q[0], q[1], q[2], q[3])
        acc = noise.add(specific_force_frd(st), n.accel_mps2)
        gyro = noise.add(st.omega_frd_radps.tolist(), n.gyro_radps)
        mag = noise.add(self.mag.body(qt), n.mag_gauss)
        pos = st.pos_ned_m.tolist()
        alt = self.home.alt_m - pos[2]
        pressure = noise.add([isa_pressure_hpa(alt)], n.baro_hpa)[0]
        fields = IMU_FIELDS | (BARO_FIELDS if self.steps % self.baro_every == 0 else 0)
        t_us = self.t_us
        sensor = mav.MAVLink_hil_sensor_message(
            t_us, *acc, *gyro, *mag, pressure, 0.0, alt, isa_temperature_c(alt), fields, 0
        )
        out = [self._pack(sensor)]
        if self.steps % self.gps_every == 0:
            out.insert(0, self._pack(self._gps(st.vel_ned_mps.tolist(), pos, t_us)))
        assert self.conn is not None
        try:
            self.conn.sendall(b"".join(out))
        except OSError as exc:
            raise FirmwareLostError(f"PX4's simulator connection failed: {exc}") from None

    def _gps(self, vel: list[float], pos: list[float], t_us: int) -> mav.MAVLink_message:
        pos = self.noise.add(pos, self.noise.noise.gps_m)
        lat, lon, alt = self.home.from_ned(pos)
        vn, ve, vd = vel
        ground = math.hypot(vn, ve)
        cog = round((math.degrees(math.atan2(ve, vn)) % 360.0) * 100.0) % 36000 if ground > 0.1 else 65535
        return mav.MAVLink_hil_gps_message(
            GPS_EPOCH_US + t_us, 3, round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0), 30, 40,
            round(ground * 100.0), round(vn * 100.0), round(ve * 100.0), round(vd * 100.0), cog, 10, 0, 0,
        )  # fmt: skip

    def _pack(self, msg: mav.MAVLink_message) -> bytes:
        enc = self.encoder
        buf = pack_frame(msg, enc)
        enc.seq = (enc.seq + 1) % 256
        return buf

    def close(self) -> None:
        """Close the connection and the listener."""
        if self.conn is not None:
            self.conn.close()
        self.listener.close()
