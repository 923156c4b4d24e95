r"""ArduPilot SITL's JSON physics interface (``--model JSON:127.0.0.1``), physics side, in lockstep.

The firmware sends a servo packet (little-endian ``<HHI16H``: magic 18458, frame rate, frame count, 16 PWM
values in µs; magic 29569 carries 32) to UDP 9002 + 10 N from an ephemeral port and blocks until the
physics answers the sender with one JSON text: the state at the end of the frame. Each answer is one
physics frame of the firmware's clock (``libraries/SITL/SIM_JSON.cpp``); so the physics drives it.

Rules this side keeps (docs/firmware-physics.md, "ArduPilot"):

- exactly one answer per frame count: a packet whose count was answered already is a resend (the firmware
  re-sends its frame every ~1.1 s of wall time while it waits) and is dropped; a smaller count than the
  last answered means the firmware restarted: the plant starts again from its initial state (and the
  firmware's clock from 0, the runner's going on);
- the answer is framed ``"\\n{...}\\n"`` with no space after a colon (SIM_JSON reads vectors with
  ``sscanf("[%f, %f, %f]")`` right after ``"key":``), every number at the precision its reader keeps
  (17 significant digits for the doubles: timestamp, position; 9 for the floats: a float32 round trip);
- the firmware's clock adds each timestamp difference truncated to whole µs, so frame k is stamped
  ``k (dt_us + 0.5) 1e-6`` s: every difference truncates to exactly ``dt_us`` (the stamps are an
  encoding; the physics keeps the integer clock ``k dt_us``);
- lockstep: :meth:`ArduPilotJsonBridge.advance_to` answers frames until the firmware has reached the
  target time, then holds the next frame unanswered (its arrival proves the firmware has finished all of
  that time: main loop, IO, its MAVLink output). Nothing is answered until the runner advances.

Sensors: the firmware makes its own IMU (with its own fixed minimum noise), compass (WMM at its home), GPS
and barometer from this state; noise added here is zero unless asked (``--sensor-noise``).
"""

from __future__ import annotations

import select
import socket
import struct
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from sim.bridge.errors import FirmwareLostError
from sim.bridge.esc import ArduPilotQuadEsc, SkidSteer, ardupilot_rover_channels
from sim.bridge.plants import QuadFirmwarePlant, RoverFirmwarePlant
from sim.bridge.sensors import GRAVITY_MPS2, NoiseSource, body_from_ned

__all__ = [
    "JSON_BASE_PORT",
    "ArduPilotJsonBridge",
    "ServoFrame",
    "json_reply",
    "parse_servo",
]

JSON_BASE_PORT = 9002  # --sim-port-out of SITL -I N: 9002 + 10 N
SERVO_MAGIC_16 = 18458
SERVO_MAGIC_32 = 29569
_SERVO_16 = struct.Struct("<HHI16H")
_SERVO_32 = struct.Struct("<HHI32H")
FRAME_TIMEOUT_S = 10.0  # a running firmware answers a state within milliseconds: silence this long is fatal

# SIM_JSON parses the timestamp and the position as doubles (17 significant digits round-trip one), the
# rest as floats (9 round-trip a float32)
_TEMPLATE = (
    '\n{"timestamp":%.17g,"imu":{"gyro":[%.9g,%.9g,%.9g],"accel_body":[%.9g,%.9g,%.9g]},'
    '"position":[%.17g,%.17g,%.17g],"velocity":[%.9g,%.9g,%.9g],"quaternion":[%.9g,%.9g,%.9g,%.9g]}\n'
)


@dataclass(frozen=True, slots=True)
class ServoFrame:
    """One servo packet: the firmware's frame count and its PWM outputs (µs; 0 = no PWM on that output)."""

    frame_count: int
    pwm_us: tuple[int, ...]


def parse_servo(data: bytes) -> ServoFrame | None:
    """A servo packet, or None for anything else (wrong magic or length)."""
    if len(data) == _SERVO_16.size:
        fields = _SERVO_16.unpack(data)
        magic = SERVO_MAGIC_16
    elif len(data) == _SERVO_32.size:
        fields = _SERVO_32.unpack(data)
        magic = SERVO_MAGIC_32
    else:
        return None
    if fields[0] != magic:
        return None
    return ServoFrame(int(fields[2]), tuple(fields[3:]))


def json_reply(timestamp_s: float, gyro: list[float], accel: list[float], pos: list[float],
               vel: list[float], quat: list[float]) -> bytes:  # fmt: skip
    """The JSON state text SIM_JSON parses (framed by newlines, no spaces, full precision)."""
    return (_TEMPLATE % (timestamp_s, *gyro, *accel, *pos, *vel, *quat)).encode()


class ServoMap:
    """What a servo packet commands the plant: rotor speeds (quad) or speed and turn rate (skid rover)."""

    def __init__(self, plant: QuadFirmwarePlant | RoverFirmwarePlant, params: Mapping[str, float]) -> None:
        """The ESC constants from the firmware's parameters; the rover's wheels from its airframe."""
        self.apply: Callable[[tuple[int, ...]], None]
        if isinstance(plant, QuadFirmwarePlant):
            af = plant.airframe
            esc = ArduPilotQuadEsc.from_params(params, af.rotor_speed_min_radps, af.rotor_speed_max_radps)
            self.esc: ArduPilotQuadEsc | None = esc
            self.apply = lambda pwm: plant.hold(esc.rotor_cmd(pwm))
        else:
            raf = plant.airframe
            left, right = ardupilot_rover_channels(params)
            skid = SkidSteer(raf.max_speed_mps, 2.0 * raf.max_speed_mps / raf.max_yaw_rate_radps)
            throttle = SkidSteer.pwm_throttle
            self.esc = None
            self.apply = lambda pwm: plant.hold(*skid.command(throttle(pwm[left]), throttle(pwm[right])))


class ArduPilotJsonBridge:
    """The plant behind ArduPilot's JSON interface, in lockstep (see the module docstring)."""

    def __init__(
        self,
        plant: QuadFirmwarePlant | RoverFirmwarePlant,
        params: Mapping[str, float],
        *,
        bind: tuple[str, int],
        frame_us: int,
        noise: NoiseSource,
        log: Callable[[str], None] = lambda text: print(text, file=sys.stderr, flush=True),
    ) -> None:
        """Bind the firmware's port (``bind``); frames of ``frame_us`` µs (a whole number of physics steps)."""
        self.plant = plant
        self.servo_map = ServoMap(plant, params)
        self.frame_us = int(frame_us)
        self.noise = noise
        self.log = log
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(bind)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self._poll = select.poll()
        self._poll.register(self.sock, select.POLLIN)
        self.address: tuple[str, int] = self.sock.getsockname()
        self.firmware: tuple[str, int] | None = None  # where the firmware sends from
        self.frames = 0  # frames answered since the firmware started: its clock is frames * frame_us
        self._origin_us = 0  # the runner's time when the firmware (re)started
        self.held: ServoFrame | None = None  # the next frame, not answered yet
        self.last_answered = -1  # frame count of the last frame answered
        self.dropped_resends = 0
        self.bad_packets = 0
        self.restarts = 0

    @property
    def t_us(self) -> int:
        """The runner's time the firmware has reached (µs): when it started plus the frames answered since."""
        return self._origin_us + self.frames * self.frame_us

    def fileno(self) -> int:
        """The firmware's socket, for the process's selector."""
        return self.sock.fileno()

    def drain(self) -> None:
        """Take what the firmware sent (non-blocking): keep its newest unanswered frame, drop resends."""
        while True:
            try:
                data, addr = self.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # an ICMP error surfacing on recv (the firmware's port closed)
            self._take(data, addr)

    def _take(self, data: bytes, addr: tuple[str, int]) -> None:
        frame = parse_servo(data)
        if frame is None:
            self.bad_packets += 1
            return
        fc = frame.frame_count
        if fc < self.last_answered:
            self._restarted(fc)
        elif fc == self.last_answered:
            self.dropped_resends += 1  # the firmware asked again for a frame we answered: it has the answer
            return
        self.firmware = addr
        self.held = frame

    def _restarted(self, fc: int) -> None:
        """A smaller frame count: the firmware started again; so does the plant."""
        self.restarts += 1
        self.log(
            f"perimeter-sim: the firmware restarted (frame count {fc} after {self.last_answered}): the "
            "plant starts again from its initial state"
        )
        self.plant.reset()
        self.noise.reset()
        self._origin_us = self.t_us  # its clock starts at 0 again; the runner's goes on
        self.frames = 0
        self.last_answered = -1

    def _await_frame(self) -> ServoFrame:
        """The next unanswered frame, waiting for it (FirmwareLostError after FRAME_TIMEOUT_S)."""
        deadline = time.monotonic() + FRAME_TIMEOUT_S
        recvfrom, poll = self.sock.recvfrom, self._poll.poll
        while self.held is None:
            if not poll(100):  # ms: one system call while the firmware computes its frame
                if time.monotonic() > deadline:
                    raise FirmwareLostError(
                        f"no servo packet from the firmware for {FRAME_TIMEOUT_S:g} s on udp "
                        f"{self.address[0]}:{self.address[1]} (at {self.t_us / 1e6:.3f} s of its clock)"
                    )
                continue
            try:
                data, addr = recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                continue  # an ICMP error surfacing on recv
            self._take(data, addr)
        return self.held

    def advance_to(self, t_target_us: int) -> None:
        """Answer frames until the firmware's clock has reached ``t_target_us`` (whole frames), then hold."""
        frame_us = self.frame_us
        dt_s = frame_us * 1e-6
        stamp_us = (frame_us + 0.5) * 1e-6
        plant, apply, sock = self.plant, self.servo_map.apply, self.sock
        if self.t_us + frame_us > t_target_us:
            return  # nothing to step (a sync, or less than a frame to go)
        while self.t_us + frame_us <= t_target_us:
            frame = self._await_frame()
            apply(frame.pwm_us)
            plant.advance(dt_s)
            self.frames += 1
            self.last_answered = frame.frame_count
            self.held = None
            assert self.firmware is not None
            sock.sendto(self._reply(self.frames * stamp_us), self.firmware)
        self._await_frame()  # the frame after the target: the firmware has finished all of it

    def _reply(self, timestamp_s: float) -> bytes:
        k = self.plant.kinematics()
        q = (k[6], k[7], k[8], k[9])
        accel = body_from_ned(q, (k[13], k[14], k[15] - GRAVITY_MPS2))  # specific force, body FRD
        noise = self.noise
        std = noise.noise
        if std.gyro_radps > 0.0 or std.accel_mps2 > 0.0:
            gyro = noise.add(k[10:13], std.gyro_radps)
            accel = noise.add(accel, std.accel_mps2)
            return json_reply(timestamp_s, gyro, accel, k[0:3], k[3:6], k[6:10])
        return (_TEMPLATE % (timestamp_s, k[10], k[11], k[12], *accel, *k[0:6], *q)).encode()

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
