"""Real ArduPilot / PX4 firmware on perimeter-sim's physics: a vehicle is a physics process and a SITL binary.

:func:`start_firmware_vehicles` starts ``perimeter-sim --physics-for ardupilot-json|px4-hil`` first (it binds
the firmware's port: ArduPilot UDP 9002 + 10 N, PX4 TCP 4560 + N; and the runner's clock link on a free
port), then the firmware from the user's build (:mod:`~perimeter_mav.runner.sitl`: ArduPilot ``--model
JSON`` with the project's parameter file after the stack's defaults; PX4 on the project's airframe,
``simulator_mavlink``), both under the launcher's pipe, so neither outlives the run. The runner's MAVLink
link goes to the firmware as with any SITL; the clock link goes to the physics
(:class:`~perimeter_mav.runner.timebase.FirmwareLockstepTimebase`). docs/firmware-physics.md.

The project's airframes (an ArduPilot parameter file, a PX4 airframe file per vehicle kind) are files of
``mission/``; the command line names them (:class:`FirmwareAirframes`): the library reads no mission data.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.runner.processes import SimProcess, SimStartError, start_sims
from perimeter_mav.runner.sitl import (
    ARDUPILOT_JSON_BASE_PORT,
    ArduPilotBuild,
    PX4Build,
    SitlProcess,
    free_instance,
    free_px4_instance,
    start_ardupilot,
    start_px4_hil,
)
from perimeter_mav.runner.timebase import FirmwareLockstepTimebase, PhysicsClock, TimebaseFactory

Stack = Literal["ardupilot", "px4"]
Kind = Literal["quad", "rover"]
Observe = Literal["firmware", "truth"]
OBSERVE_CHOICES: tuple[str, ...] = ("firmware", "truth")


@dataclass(frozen=True, slots=True)
class FirmwareAirframes:
    """The project's airframe files for each stack and vehicle kind (``mission/ardupilot``, ``mission/px4``)."""

    ardupilot_quad: Path
    ardupilot_rover: Path
    px4_quad: Path
    px4_rover: Path

    def of(self, stack: Stack, kind: Kind) -> Path:
        """The file for ``stack`` and ``kind``."""
        return {
            ("ardupilot", "quad"): self.ardupilot_quad,
            ("ardupilot", "rover"): self.ardupilot_rover,
            ("px4", "quad"): self.px4_quad,
            ("px4", "rover"): self.px4_rover,
        }[(stack, kind)]


@dataclass(frozen=True, slots=True)
class PhysicsOptions:
    """What the physics process models: flight dynamics, wind, seed, sensor noise; what the runner observes.

    ``observe``: "firmware" (the firmware's own estimate, as on a real vehicle) or "truth" (the physics'
    ground truth at the end of each advance: repeatable where the firmware's telemetry is not, PX4).
    """

    fdm: str = "native"
    wind: str | None = None
    seed: int = 0
    sensor_noise: str | None = None
    observe: Observe = "firmware"

    def sim_args(self, kind: Kind) -> list[str]:
        """The physics process's options (the rover has one model, and no wind)."""
        args = ["--seed", str(self.seed)]
        if kind == "quad":
            args += ["--fdm", self.fdm]
            if self.wind:
                args.append(f"--wind={self.wind}")
        if self.sensor_noise:
            args.append(f"--sensor-noise={self.sensor_noise}")
        return args


@dataclass(slots=True)
class FirmwareVehicle:
    """One vehicle: its physics process and its firmware (stopped together)."""

    name: str
    stack: Stack
    kind: Kind
    physics: SimProcess
    firmware: SitlProcess
    observe: Observe = "firmware"

    @property
    def url(self) -> str:
        """The firmware's MAVLink endpoint (the runner's link)."""
        return self.firmware.url

    @property
    def clock_url(self) -> str:
        """The physics process's clock link."""
        return self.physics.url

    @property
    def ready_line(self) -> str:
        """What runs: the firmware's line and the physics'."""
        return f"{self.firmware.ready_line}; {self.physics.ready_line}"

    def clock(self, link: VehicleLink) -> PhysicsClock:
        """The timebase's view of this vehicle's clock over ``link`` (the clock link, opened by the caller)."""
        return PhysicsClock(link, barrier=self.stack == "px4", truth=self.observe == "truth")

    def stop(self) -> None:
        """The firmware first (the physics it waits on stays until then), then the physics."""
        try:
            self.firmware.stop()
        finally:
            self.physics.stop()


@dataclass(frozen=True, slots=True)
class VehicleSpec:
    """One vehicle to start: its name, kind, home (lat, lon, alt AMSL) and heading, system id (ArduPilot)."""

    name: str
    kind: Kind
    home: tuple[float, float, float]
    sysid: int | None = None
    heading_deg: float = 0.0

    @property
    def home_arg(self) -> str:
        """``LAT,LON,ALT,HEADING`` as ArduPilot and perimeter-sim take it."""
        h = self.home
        return f"{h[0]:.9f},{h[1]:.9f},{h[2]:.3f},{self.heading_deg:g}"


def start_firmware_vehicles(
    stack: Stack,
    sitl_dir: str | Path,
    specs: list[VehicleSpec],
    *,
    airframes: FirmwareAirframes,
    options: PhysicsOptions,
) -> list[FirmwareVehicle]:
    """Start every vehicle: all the physics processes at once (they load side by side), then each firmware.

    Every process started is stopped if any start fails (see the module docstring).
    """
    files = [airframes.of(stack, spec.kind) for spec in specs]
    for spec, airframe in zip(specs, files, strict=True):
        if not airframe.is_file():
            raise SimStartError(f"{spec.name}: the airframe file {airframe} is missing")
    with _instance_lock():  # another run starting its vehicles now (an experiment's worker) waits for ours
        return _start(stack, sitl_dir, specs, files, options)


@contextlib.contextmanager
def _instance_lock() -> Iterator[None]:
    """Exclusive use of the instance numbers while one run picks its own and its processes bind their ports."""
    path = f"{tempfile.gettempdir()}/perimeter-mav-sitl-instances.lock"
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _start(
    stack: Stack, sitl_dir: str | Path, specs: list[VehicleSpec], files: list[Path], options: PhysicsOptions
) -> list[FirmwareVehicle]:
    """The physics processes, then the firmware (the caller holds the instance lock)."""
    instances = _instances(stack, sitl_dir, len(specs))
    interface = "ardupilot-json" if stack == "ardupilot" else "px4-hil"
    physics = start_sims(
        [
            (
                f"{spec.name}-physics",
                [
                    "--physics-for", interface, "--vehicle", spec.kind, "--instance", str(n), "--lockstep",
                    f"--home={spec.home_arg}", "--firmware-params", str(airframe), *options.sim_args(spec.kind),
                ],
            )
            for spec, airframe, n in zip(specs, files, instances, strict=True)
        ]
    )  # fmt: skip
    vehicles: list[FirmwareVehicle] = []
    try:
        for spec, airframe, n, phys in zip(specs, files, instances, physics, strict=True):
            if stack == "ardupilot":
                firmware = start_ardupilot(
                    spec.name, ArduPilotBuild.find(sitl_dir), vehicle="copter" if spec.kind == "quad" else "rover",
                    instance=n, home=spec.home_arg, sysid=spec.sysid, json_physics=True, extra_defaults=[airframe],
                )  # fmt: skip
            else:
                firmware = start_px4_hil(spec.name, PX4Build.find(sitl_dir), airframe=airframe, instance=n)
            vehicles.append(FirmwareVehicle(spec.name, stack, spec.kind, phys, firmware, options.observe))
    except BaseException:
        stop_all(vehicles)
        for phys in physics[len(vehicles) :]:
            phys.stop()
        raise
    return vehicles


def _instances(stack: Stack, sitl_dir: str | Path, count: int) -> list[int]:
    """``count`` free instance numbers of the stack (its ports and the physics' port of each; builds checked)."""
    out: list[int] = []
    if stack == "ardupilot":
        ArduPilotBuild.find(sitl_dir)
        for _ in range(count):
            first = out[-1] + 1 if out else 0
            out.append(free_instance(first, base_ports=(5760, 5762, 5763, 5501, ARDUPILOT_JSON_BASE_PORT)))
    else:
        PX4Build.find(sitl_dir)
        for _ in range(count):
            out.append(free_px4_instance(out[-1] + 1 if out else 0, simulator_port=True))
    return out


def firmware_timebase(firmware: Sequence[FirmwareVehicle], clock_links: list[VehicleLink]) -> TimebaseFactory:
    """The lockstep timebase of real firmware on perimeter-sim's physics; opens each vehicle's clock link.

    The links are appended to ``clock_links`` as they open: the caller closes them.
    """
    for v in firmware:
        clock_links.append(VehicleLink(v.clock_url, name=f"{v.name}-physics"))
    clocks = [v.clock(link) for v, link in zip(firmware, clock_links, strict=True)]
    return functools.partial(FirmwareLockstepTimebase, clocks=clocks)


def stop_all(vehicles: list[FirmwareVehicle]) -> None:
    """Stop every vehicle, newest first; a failure or a Ctrl-C while stopping one stops the rest first."""
    pending: BaseException | None = None
    for v in reversed(vehicles):
        try:
            v.stop()
        except BaseException as exc:  # re-raised below, once every vehicle has been stopped
            pending = pending or exc
    if pending is not None:
        raise pending
