"""``perimeter-sim``: simulated vehicles (quad or rover) speaking MAVLink 2 over UDP, like SITL -I N (``--count K``: K).

See docs/sim-mavlink.md for the full protocol. The process prints exactly one ready line on stdout, then
serves until SIGINT/SIGTERM (exit 0). Bad arguments: one line on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import socket
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

if "--physics-for" in sys.argv:
    # The physics of a firmware is one ping-pong with it, frame by frame: BLAS helper threads (numpy's
    # OpenBLAS pool, woken by a 3x3 product and spinning after it) would only take the cores both need.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from perimeter_mav.geo import GeoError, GeoOrigin
from perimeter_mav.mavwire import SigningKeyError, signing_key_from_text
from sim.autopilot.messages import VehicleSetup
from sim.autopilot.params import ParamError
from sim.autopilot.protocol import VehicleProtocol
from sim.clock import LockstepClock, RealtimeClock
from sim.mavlink_io import EndpointConfig, VehicleEndpoint, build_stack
from sim.server import VehicleServer

DEFAULT_HOME = (-35.363261, 149.165230, 584.0, 353.0)  # ArduPilot SITL's CMAC field, heading 353 deg
BASE_PORT = 14560
PORT_STRIDE = 10
MAX_COUNT = 100

_EPILOG = f"""\
ports: listens on UDP 127.0.0.1:{BASE_PORT}+{PORT_STRIDE}*N for --instance N unless --port is given; every
  address that sends a datagram gets the telemetry; each --out HOST:PORT is pushed to as well.
  The default --sysid is N+1 (as PX4 SITL's multi-instance).
home: --home LAT,LON,ALT,HEADING (deg, deg, m AMSL, deg); default {",".join(str(v) for v in DEFAULT_HOME)}.
  The local NED origin is home.
lockstep protocol (--lockstep): time stands still until a client sends COMMAND_LONG
  MAV_CMD_USER_1 (31010) to this system, component 1, with param1 = seconds to advance (>= 0, rounded to
  the 10 ms autopilot tick, at most 3600). The vehicle steps that many ticks, sends every stream message
  that came due (stamped with sim time), then a COMMAND_ACK (command 31010, result ACCEPTED,
  result_param2 = sim time in ms) to the requester, last. Messages received between advances are
  handled at the current sim time, in arrival order. Same inputs give the same bytes.
many vehicles: --count K serves K vehicles from one process, vehicle i on port P+i with sysid S+i (P and S
  as above); --vehicle and --home once (every vehicle) or K times (one each). In lockstep the vehicles a
  client advances step together: each parks its advance until every one of them has asked, then all step,
  each to its own time, and each answers its own client (docs/sim-mavlink.md).
signing: --signing-key KEY (64 hex chars = the 32-byte key; anything else is hashed with SHA-256, as
  MAVProxy's 'signing setup' does): only correctly signed messages are accepted, others are counted,
  dropped and reported by STATUSTEXT; everything sent is signed.
"""


class CliError(Exception):
    """A command-line value that cannot be used."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        """One line on stderr and exit 2, no usage dump."""
        raise CliError(message)


def _home(text: str) -> tuple[float, float, float, float]:
    parts = text.split(",")
    if len(parts) != 4:
        raise argparse.ArgumentTypeError(f"--home wants LAT,LON,ALT,HEADING, got {text!r}")
    try:
        lat, lon, alt, hdg = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--home wants four numbers LAT,LON,ALT,HEADING, got {text!r}"
        ) from None
    if not all(math.isfinite(v) for v in (lat, lon, alt, hdg)) or abs(lat) > 90 or abs(lon) > 180:
        raise argparse.ArgumentTypeError(f"--home {text!r}: latitude in [-90, 90], longitude in [-180, 180]")
    return lat, lon, alt, hdg


def _hostport(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"--out wants HOST:PORT, got {text!r}")
    try:
        p = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--out {text!r}: port must be an integer") from None
    if not 1 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"--out {text!r}: port must be in 1..65535")
    return host, p


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--param wants NAME=VALUE, got {text!r}")
    try:
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {text!r}: value must be a number") from None


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def _nonnegative(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The ``perimeter-sim`` argument parser."""
    p = _Parser(
        prog="perimeter-sim",
        description="A simulated quadrotor or rover that MAVLink clients fly like ArduPilot or PX4 SITL.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--vehicle",
        choices=("quad", "rover"),
        action="append",
        help="vehicle kind (default quad); with --count K once (every vehicle) or K times (one each, in order)",
    )
    p.add_argument(
        "--count", type=int, default=1, metavar="K", help="vehicles in this process (default 1; below)"
    )
    p.add_argument(
        "--instance", "-I", type=int, default=0, help="instance number N (port and sysid defaults)"
    )
    p.add_argument(
        "--autopilot", choices=("ardupilot", "px4"), default="ardupilot", help="flavour to emulate"
    )
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, help=f"UDP port to listen on (default {BASE_PORT}+{PORT_STRIDE}*N)")
    p.add_argument("--out", type=_hostport, action="append", default=[], help="also push to HOST:PORT")
    p.add_argument("--sysid", type=int, help="MAVLink system id (default N+1)")
    p.add_argument(
        "--home",
        type=_home,
        action="append",
        help="LAT,LON,ALT,HEADING of home; with --count K once (every vehicle) or K times (one each)",
    )
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--speedup", type=_positive, default=1.0, help="realtime speed-up factor (default 1)")
    clock.add_argument("--lockstep", action="store_true", help="advance only on MAV_CMD_USER_1 (see below)")
    p.add_argument("--param", type=_param, action="append", default=[], help="autopilot NAME=VALUE at boot")
    p.add_argument("--signing-key", help="require MAVLink 2 signing with this key (hex-64 or passphrase)")
    p.add_argument("--airframe", help="airframe TOML name or path (default per vehicle kind)")
    p.add_argument(
        "--physics-hz",
        type=_positive,
        default=None,
        help="physics rate in Hz (default 1000; --physics-for: a whole number of steps per frame, >= 800 Hz)",
    )
    p.add_argument("--seed", type=int, default=0, help="model seed (default 0; also the turbulence seed)")
    p.add_argument(
        "--thrust-scale",
        type=_positive,
        default=1.0,
        metavar="X",
        help="quad: multiply the rotors' thrust coefficient (a motor tolerance; default 1)",
    )
    p.add_argument(
        "--motor-tau-scale",
        type=_positive,
        default=1.0,
        metavar="X",
        help="quad: multiply the motor time constant (default 1)",
    )
    p.add_argument(
        "--fdm", choices=("native", "jsbsim"), default="native", help="quad flight dynamics (default native)"
    )
    p.add_argument(
        "--wind", metavar="SPEC", help="wind, e.g. 'steady=3,0,0;turb=light' (docs/jsbsim-and-wind.md)"
    )
    p.add_argument(
        "--ready-after",
        type=_nonnegative,
        default=1.0,
        metavar="S",
        help="sim seconds after boot until the simulated EKF and GPS are ready: home and EKF origin set, "
        "pre-arm checks pass (default 1; ArduPilot SITL needs about 40)",
    )
    p.add_argument(
        "--exit-on-eof",
        action="store_true",
        help="exit when stdin reaches end of file: a launcher keeps a pipe open, so the vehicle ends with "
        "the process that started it, whatever killed that",
    )
    p.add_argument("--stand-in-model", action="store_true", help=argparse.SUPPRESS)
    fw = p.add_argument_group(
        "physics for someone else's firmware (docs/firmware-physics.md): the plant driven by real ArduPilot "
        "or PX4 SITL's motor outputs instead of perimeter-sim's own autopilot"
    )
    fw.add_argument(
        "--physics-for",
        choices=("ardupilot-json", "px4-hil"),
        help="be the physics of ArduPilot SITL --model JSON (UDP 9002+10N) or PX4 SITL simulator_mavlink "
        "(TCP 4560+N); --port is then the runner's lockstep clock link",
    )
    fw.add_argument(
        "--firmware-params",
        action="append",
        default=[],
        metavar="FILE",
        help="the firmware's parameter file(s) the plant's ESC map is read from (ArduPilot .parm, PX4 "
        "airframe); later ones override, as the firmware loads them",
    )
    fw.add_argument(
        "--frame-us",
        type=int,
        metavar="US",
        help="the firmware's frame in µs (default ArduCopter 1000, ArduRover 2500, PX4 4000)",
    )
    fw.add_argument("--firmware-port", type=int, metavar="P", help="the firmware's port (default above)")
    fw.add_argument(
        "--sensor-noise",
        metavar="SPEC",
        help="Gaussian noise std, e.g. 'accel=0.02,gyro=0.002,mag=0.001,baro=0.002,gps=0' (default: none "
        "for ArduPilot, which adds its own; PX4 needs some: that spec)",
    )
    return p


def _make_model(args: argparse.Namespace, kind: str, setup: VehicleSetup, *, warm: bool = True) -> Any:
    if args.stand_in_model:
        from sim.autopilot._kinematic import KinematicVehicle

        return KinematicVehicle(kind)
    try:
        from sim.models import make_vehicle
    except ImportError as exc:  # pragma: no cover - depends on the tree
        raise CliError(f"the physics model sim.models is not available ({exc})") from exc
    wind = None
    if args.wind is not None:
        from sim.wind import parse_wind

        try:
            wind = parse_wind(args.wind, default_seed=setup.seed)
        except ValueError as exc:
            raise CliError(f"--wind: {exc}") from exc
    physics_hz = args.physics_hz or 1000.0
    common: dict[str, Any] = {"airframe": args.airframe, "physics_hz": physics_hz, "seed": setup.seed}
    try:
        if kind == "quad" and (setup.thrust_scale != 1.0 or setup.motor_tau_scale != 1.0):
            from sim.dynamics.airframe import load_quad_airframe

            base = load_quad_airframe(args.airframe or "quad_paper")
            common["params"] = {
                "thrust_coeff_n_per_radps2": base.thrust_coeff_n_per_radps2 * setup.thrust_scale,
                "motor_time_constant_s": base.motor_time_constant_s * setup.motor_tau_scale,
            }
        model = make_vehicle(kind, fdm=args.fdm, wind=wind, **common)
        if (
            warm
        ):  # compile/load the jitted step on a throwaway instance so the first tick after "ready" is fast
            spare = make_vehicle(kind, airframe=args.airframe, physics_hz=physics_hz)
            spare.step(spare.physics_dt_s)
    except (KeyError, ValueError, OSError) as exc:
        raise CliError(f"cannot build the {kind} model: {exc}") from exc
    return model


def _resolve(host: str, port: int) -> tuple[str, int]:
    """--out HOST -> an IPv4 address, once (sendto would resolve a name on every datagram)."""
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as exc:
        raise CliError(f"--out {host}:{port}: cannot resolve {host!r} ({exc})") from exc
    return str(infos[0][4][0]), port


def _params_by_kind(args: argparse.Namespace, kinds: Sequence[str]) -> dict[str, dict[str, float]]:
    """The ``--param`` values each kind of vehicle takes (a name is set on every vehicle whose stack has it).

    A name no vehicle has, or a value its stack refuses, is an error (before the slower model build).
    """
    from sim.autopilot.ardupilot import ArduPilotFlavour
    from sim.autopilot.params import ParamTable
    from sim.autopilot.px4 import PX4Flavour

    flavour_of = ArduPilotFlavour if args.autopilot == "ardupilot" else PX4Flavour
    tables = {kind: ParamTable(flavour_of(kind).param_specs()) for kind in dict.fromkeys(kinds)}
    out: dict[str, dict[str, float]] = {kind: {} for kind in tables}
    for name, value in args.param:
        takers = [kind for kind, table in tables.items() if name in table] or list(tables)[:1]
        for kind in takers:
            try:
                tables[kind].set(name, value)
            except ParamError as exc:
                raise CliError(
                    f"--param {name}={value:g}: {exc} ({args.autopilot} {'/'.join(tables)})"
                ) from exc
            out[kind][name] = value
    return out


@dataclass(frozen=True, slots=True)
class _VehicleSpec:
    """One vehicle of the process: its kind, port, system id, instance number and boot setup."""

    kind: str
    port: int
    sysid: int
    instance: int
    boot: VehicleSetup


def _per_vehicle(values: list[Any] | None, default: Any, count: int, flag: str) -> list[Any]:
    """A flag given once (every vehicle), ``count`` times (one each) or never (``default``)."""
    if values is None:
        return [default] * count
    if len(values) == 1:
        return values * count
    if len(values) != count:
        raise CliError(
            f"{flag} given {len(values)} times for --count {count}: accepted once (every vehicle) "
            f"or {count} times (one per vehicle, in order)"
        )
    return values


def _vehicle_specs(args: argparse.Namespace) -> list[_VehicleSpec]:
    """Ports P, P+1, ..., system ids S, S+1, ..., instances N, N+1, ... of the ``--count`` vehicles."""
    count = args.count
    if not 1 <= count <= MAX_COUNT:
        raise CliError(f"--count {count}: accepted 1..{MAX_COUNT}")
    if args.instance < 0 or args.instance > 99:
        raise CliError(f"--instance {args.instance}: accepted 0..99")
    port = args.port if args.port is not None else BASE_PORT + PORT_STRIDE * args.instance
    if not 0 <= port <= 65535:
        raise CliError(f"--port {port}: accepted 0..65535 (0 = any free port)")
    if port and port + count - 1 > 65535:
        raise CliError(
            f"--port {port} with --count {count}: ports up to {port + count - 1}, accepted 0..65535"
        )
    sysid = args.sysid if args.sysid is not None else args.instance + 1
    if not 1 <= sysid <= 250:
        raise CliError(f"--sysid {sysid}: accepted 1..250")
    if sysid + count - 1 > 250:
        raise CliError(
            f"--sysid {sysid} with --count {count}: system ids up to {sysid + count - 1}, accepted 1..250"
        )
    kinds = _per_vehicle(args.vehicle, "quad", count, "--vehicle")
    homes = _per_vehicle(args.home, DEFAULT_HOME, count, "--home")
    specs = []
    for i, (kind, home) in enumerate(zip(kinds, homes, strict=True)):
        try:
            GeoOrigin(*home[:3])  # a bad home fails here, before the (slower) model build
        except GeoError as exc:
            raise CliError(str(exc)) from exc
        boot = VehicleSetup(home, args.seed, args.thrust_scale, args.motor_tau_scale)
        specs.append(_VehicleSpec(kind, port + i if port else 0, sysid + i, args.instance + i, boot))
    return specs


def _configure(args: argparse.Namespace) -> VehicleServer:
    specs = _vehicle_specs(args)
    key = None
    if args.signing_key is not None:
        try:
            key = signing_key_from_text(args.signing_key)
        except SigningKeyError as exc:
            raise CliError(str(exc)) from exc
    params = _params_by_kind(args, [spec.kind for spec in specs])  # before the (slower) model build
    builders = [_VehicleBuilder(args, spec, params[spec.kind]) for spec in specs]
    warmed: set[str] = set()
    protocols = []
    for builder in builders:
        protocols.append(builder.boot(warm=builder.spec.kind not in warmed))
        warmed.add(builder.spec.kind)
    outs = [_resolve(host, p) for host, p in args.out]
    clock = LockstepClock() if args.lockstep else RealtimeClock(args.speedup)
    endpoints: list[VehicleEndpoint] = []
    try:
        for builder, protocol in zip(builders, protocols, strict=True):
            port = builder.spec.port
            try:
                config = EndpointConfig((args.host, port), outs, key)
                endpoints.append(
                    VehicleEndpoint(protocol, config, lockstep=args.lockstep, rebuild=builder.rebuild)
                )
            except OSError as exc:
                raise CliError(f"cannot listen on udp {args.host}:{port}: {exc.strerror or exc}") from exc
    except BaseException:
        for endpoint in endpoints:
            endpoint.close()
        raise
    return VehicleServer(endpoints, clock, exit_on_eof_fd=0 if args.exit_on_eof else None)


class _VehicleBuilder:
    """One vehicle as the command line describes it: at boot, and again at each lockstep reset."""

    def __init__(self, args: argparse.Namespace, spec: _VehicleSpec, params: dict[str, float]) -> None:
        self.args = args
        self.spec = spec
        self.params = params

    def build(self, setup: VehicleSetup, *, warm: bool = False) -> VehicleProtocol:
        """The vehicle at ``setup``'s home and seed."""
        args = self.args
        s_lat, s_lon, s_alt, s_heading = setup.home
        try:
            s_origin = GeoOrigin(s_lat, s_lon, s_alt)
        except GeoError as exc:
            raise ValueError(str(exc)) from exc
        model = _make_model(args, self.spec.kind, setup, warm=warm)
        model.reset(np.zeros(3), math.radians(s_heading))
        return build_stack(
            model,
            autopilot=args.autopilot,
            home=s_origin,
            instance=self.spec.instance,
            lockstep=args.lockstep,
            params=dict(self.params),
            sysid=self.spec.sysid,
            ready_after_s=args.ready_after,
        )

    def boot(self, *, warm: bool) -> VehicleProtocol:
        """The vehicle at boot (``warm``: load its compiled step on a throwaway model first)."""
        try:
            return self.build(self.spec.boot, warm=warm)
        except ParamError as exc:
            raise CliError(f"--param: {exc}") from exc
        except ValueError as exc:
            raise CliError(str(exc)) from exc

    def rebuild(self, setup: VehicleSetup) -> VehicleProtocol:
        """The lockstep reset's vehicle (a bad setup: ValueError, the vehicle keeps running)."""
        try:
            return self.build(setup)
        except CliError as exc:
            raise ValueError(str(exc)) from exc


def _never_preempt_the_driver() -> None:
    """Lockstep: run as a batch task (Linux SCHED_BATCH, no privilege needed), so that waking up never preempts.

    A lockstep vehicle works only while its driver waits for it. On a machine with fewer cores than
    processes (2 cores: a runner and two vehicles), the second vehicle woken by the runner's advance used to
    preempt the runner inside that send, before it had sent the rest of the tick and gone to wait: the
    decision latency then held a vehicle's whole step (`perimeter-mav bench loop`, docs/sim-mavlink.md).
    Elsewhere (no SCHED_BATCH) nothing changes.
    """
    policy = getattr(os, "SCHED_BATCH", None)
    if policy is None:
        return
    with contextlib.suppress(OSError):  # a policy this kernel refuses: run as before
        os.sched_setscheduler(0, policy, os.sched_param(0))


def _ready_line(args: argparse.Namespace, server: VehicleServer) -> str:
    """The one line on stdout: kind, flavour, system id and UDP endpoint (lists with --count K > 1)."""
    endpoints = server.endpoints
    kinds = [e.autopilot.kind for e in endpoints]
    kind = kinds[0] if len(set(kinds)) == 1 else ",".join(kinds)
    sysids = ",".join(str(e.protocol.sysid) for e in endpoints)
    udp = ",".join(f"{h}:{p}" for h, p in (e.address for e in endpoints))
    count = f" count={len(endpoints)}" if len(endpoints) > 1 else ""
    outs = ",".join(f"{h}:{p}" for h, p in endpoints[0].config.outs) or "none"
    signing = "on" if endpoints[0].config.signing_key else "off"
    return (
        f"perimeter-sim ready: {kind} {args.autopilot}{count} sysid={sysids} udp={udp} out={outs} "
        f"clock={server.clock.describe()} signing={signing} fdm={args.fdm}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the simulated vehicles; returns the process exit code."""
    try:
        args = build_parser().parse_args(argv)
        if args.physics_for is not None:
            from sim.bridge.cli import run

            return run(args)
        server = _configure(args)
        if server.clock.lockstep:
            _never_preempt_the_driver()
    except CliError as exc:
        print(f"perimeter-sim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # interrupted while starting up
        return 0
    server.install_signal_handlers()  # before the ready line: a signal right after it must stop us cleanly
    print(_ready_line(args, server), flush=True)
    try:
        return server.run()
    except KeyboardInterrupt:  # a second Ctrl-C during shutdown
        return 0


if __name__ == "__main__":
    sys.exit(main())
