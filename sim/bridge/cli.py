"""``perimeter-sim --physics-for ardupilot-json|px4-hil``: the command line's physics process, built and run.

:func:`run` takes perimeter-sim's parsed arguments (``sim.__main__``): one vehicle (``--vehicle``, ``--home``,
``--airframe``, ``--fdm``, ``--wind``, ``--seed``, the motor scales), the firmware's parameter files
(``--firmware-params``, repeatable), the frame (``--frame-us``), the sensors' noise (``--sensor-noise``) and
the ports (``--firmware-port``, ``--port`` for the runner's clock link). Bad input: one line, exit 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

from perimeter_mav.geo import GeoError, GeoOrigin
from perimeter_mav.mavwire import mavlink2 as mav
from sim.bridge.ardupilot_json import JSON_BASE_PORT, ArduPilotJsonBridge
from sim.bridge.clock_link import ClockLink
from sim.bridge.esc import EscError
from sim.bridge.firmware_params import FirmwareParamsError, read_params
from sim.bridge.plants import QuadFirmwarePlant, RoverFirmwarePlant, make_firmware_plant
from sim.bridge.px4_hil import HIL_BASE_PORT, Px4HilBridge
from sim.bridge.sensors import NoiseSource, SensorNoise
from sim.bridge.server import Bridge, PhysicsServer
from sim.clock import RealtimeClock

__all__ = ["INTERFACES", "PhysicsSpec", "run"]

INTERFACES = ("ardupilot-json", "px4-hil")
#: the firmware's frame (µs) by interface and vehicle: ArduCopter needs a gyro rate >= 1.8 x its 400 Hz loop
#: (frames <= 1.316 ms; 1.25 ms is two IMU samples per loop), Rover >= 1.8 x its 50 Hz (5 ms: 200 Hz);
#: PX4 runs its IMU at IMU_INTEG_RATE 250 Hz, its differential rover's controller at 100 Hz (one run a step)
DEFAULT_FRAME_US = {
    ("ardupilot-json", "quad"): 1250,
    ("ardupilot-json", "rover"): 5000,
    ("px4-hil", "quad"): 4000,
    ("px4-hil", "rover"): 10000,
}
QUAD_MIN_PHYSICS_HZ = 800.0  # the quadrotor's default: the frame rate's smallest multiple at or above this
#: PX4 marks a sensor stale after 100 exactly equal readings: the default noise is above one quantisation
#: step of IMU 0 (4.8e-3 m/s^2, 1.07e-3 rad/s); ArduPilot adds its own minimum noise, so none here
DEFAULT_NOISE = {
    "ardupilot-json": SensorNoise(),
    "px4-hil": SensorNoise(accel_mps2=0.02, gyro_radps=0.002, mag_gauss=0.001, baro_hpa=0.002),
}
NOT_FOR_PHYSICS = ("count", "param", "out", "signing_key")


class PhysicsCliError(ValueError):
    """A command-line value the physics process cannot use (one line: what and what is accepted)."""


@dataclass(frozen=True, slots=True)
class PhysicsSpec:
    """What the command line asks for, checked."""

    interface: str
    kind: str
    instance: int
    sysid: int
    home: GeoOrigin
    heading_deg: float
    frame_us: int
    physics_hz: float
    firmware_port: int
    clock_port: int
    noise: SensorNoise


def _spec(args: argparse.Namespace) -> PhysicsSpec:
    """The checked spec of ``args`` (PhysicsCliError naming the flag)."""
    iface = args.physics_for
    for name in NOT_FOR_PHYSICS:
        value = getattr(args, name)
        if value not in (None, [], 1):
            raise PhysicsCliError(f"--{name.replace('_', '-')} does not apply to --physics-for (one vehicle)")
    kinds, homes = args.vehicle or ["quad"], args.home or [(-35.363261, 149.165230, 584.0, 353.0)]
    if len(kinds) != 1 or len(homes) != 1:
        raise PhysicsCliError("--physics-for: one vehicle: --vehicle and --home at most once")
    kind = kinds[0]
    n = args.instance
    if not 0 <= n <= 99:
        raise PhysicsCliError(f"--instance {n}: accepted 0..99")
    lat, lon, alt, heading = homes[0]
    try:
        home = GeoOrigin(lat, lon, alt)
    except GeoError as exc:
        raise PhysicsCliError(str(exc)) from None
    frame_us = args.frame_us or DEFAULT_FRAME_US[(iface, kind)]
    if not 100 <= frame_us <= 20000:
        raise PhysicsCliError(f"--frame-us {frame_us}: accepted 100..20000")
    frame_hz = 1e6 / frame_us
    if args.physics_hz is not None:
        physics_hz = args.physics_hz
    else:
        physics_hz = (
            frame_hz * math.ceil(QUAD_MIN_PHYSICS_HZ / frame_hz - 1e-9) if kind == "quad" else frame_hz
        )
    steps = frame_us * 1e-6 * physics_hz
    if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
        raise PhysicsCliError(
            f"--frame-us {frame_us} with --physics-hz {physics_hz:g}: accepted a whole number of physics steps"
        )
    base = JSON_BASE_PORT + 10 * n if iface == "ardupilot-json" else HIL_BASE_PORT + n
    try:
        noise = SensorNoise.parse(args.sensor_noise or "", DEFAULT_NOISE[iface])
    except ValueError as exc:
        raise PhysicsCliError(f"--sensor-noise: {exc}") from None
    sysid = args.sysid if args.sysid is not None else n + 1
    clock_port = args.port if args.port is not None else 14560 + 10 * n
    firmware_port = args.firmware_port if args.firmware_port is not None else base
    for flag, port in (("--port", clock_port), ("--firmware-port", firmware_port)):
        if not 0 <= port <= 65535:
            raise PhysicsCliError(f"{flag} {port}: accepted 0..65535")
    if not 1 <= sysid <= 250:
        raise PhysicsCliError(f"--sysid {sysid}: accepted 1..250")
    return PhysicsSpec(
        iface, kind, n, sysid, home, heading, frame_us, physics_hz, firmware_port, clock_port, noise
    )


def _plant(args: argparse.Namespace, spec: PhysicsSpec) -> QuadFirmwarePlant | RoverFirmwarePlant:
    wind = None
    if args.wind is not None:
        from sim.wind import parse_wind

        wind = parse_wind(args.wind, default_seed=args.seed)
    overrides: dict[str, float] | None = None
    if spec.kind == "quad" and (args.thrust_scale != 1.0 or args.motor_tau_scale != 1.0):
        from sim.dynamics.airframe import load_quad_airframe

        base = load_quad_airframe(args.airframe or "quad_paper")
        overrides = {
            "thrust_coeff_n_per_radps2": base.thrust_coeff_n_per_radps2 * args.thrust_scale,
            "motor_time_constant_s": base.motor_time_constant_s * args.motor_tau_scale,
        }
    return make_firmware_plant(
        spec.kind,
        airframe=args.airframe,
        physics_hz=spec.physics_hz,
        fdm=args.fdm,
        wind=wind,
        yaw_rad=math.radians(spec.heading_deg),
        params=overrides,
    )


def build(args: argparse.Namespace) -> tuple[PhysicsServer, PhysicsSpec]:
    """The physics process of ``args`` (PhysicsCliError for anything it cannot use)."""
    spec = _spec(args)
    flavour = "ardupilot" if spec.interface == "ardupilot-json" else "px4"
    try:
        params = read_params(args.firmware_params, flavour=flavour)
        plant = _plant(args, spec)
    except (FirmwareParamsError, KeyError, ValueError, OSError) as exc:
        raise PhysicsCliError(f"cannot build the {spec.kind} plant: {exc}") from None
    noise = NoiseSource(spec.noise, args.seed)
    bridge: Bridge
    try:
        if spec.interface == "ardupilot-json":
            bridge = ArduPilotJsonBridge(
                plant, params, bind=(args.host, spec.firmware_port), frame_us=spec.frame_us, noise=noise
            )
        else:
            bridge = Px4HilBridge(
                plant, params, bind=(args.host, spec.firmware_port), home=spec.home,
                step_us=spec.frame_us, noise=noise,
            )  # fmt: skip
    except EscError as exc:
        raise PhysicsCliError(f"--firmware-params: {exc}") from None
    except OSError as exc:
        raise PhysicsCliError(
            f"cannot bind the firmware's port {args.host}:{spec.firmware_port}: {exc.strerror or exc}"
        ) from None
    mav_type = mav.MAV_TYPE_QUADROTOR if spec.kind == "quad" else mav.MAV_TYPE_GROUND_ROVER
    try:
        clock_link = ClockLink(
            (args.host, spec.clock_port), sysid=spec.sysid, mav_type=mav_type, home=spec.home,
            truth=lambda: plant.state,
        )  # fmt: skip
    except OSError as exc:
        bridge.close()
        raise PhysicsCliError(
            f"cannot listen on udp {args.host}:{spec.clock_port}: {exc.strerror or exc}"
        ) from None
    realtime = None if args.lockstep else RealtimeClock(args.speedup)
    server = PhysicsServer(
        bridge, clock_link, realtime=realtime, exit_on_eof_fd=0 if args.exit_on_eof else None
    )
    return server, spec


def ready_line(args: argparse.Namespace, server: PhysicsServer, spec: PhysicsSpec) -> str:
    """The one line on stdout (the runner reads ``udp=HOST:PORT``, the clock link)."""
    host, port = server.clock_link.address
    fw_host, fw_port = server.bridge.address
    proto = "udp" if spec.interface == "ardupilot-json" else "tcp"
    clock = "lockstep" if args.lockstep else f"realtime x{args.speedup:g}"
    return (
        f"perimeter-sim ready: {spec.kind} physics-for {spec.interface} sysid={spec.sysid} udp={host}:{port} "
        f"firmware={proto}:{fw_host}:{fw_port} frame_us={spec.frame_us} clock={clock} fdm={args.fdm} "
        f"noise={spec.noise.describe()}"
    )


def run(args: argparse.Namespace) -> int:
    """Build and serve (exit 2 on bad input, 1 when the firmware is lost, 0 when stopped)."""
    try:
        server, spec = build(args)
    except PhysicsCliError as exc:
        print(f"perimeter-sim: error: {exc}", file=sys.stderr)
        return 2
    server.install_signal_handlers()
    print(ready_line(args, server, spec), flush=True)
    return server.run()
