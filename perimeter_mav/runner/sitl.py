"""Starting real ArduPilot SITL and PX4 SITL (SIH) vehicles from a build the user made from public source.

A build is a source tree after ``./waf copter rover`` (ArduPilot) or ``make px4_sitl_default`` (PX4); see
docs/runner.md for how to make one. Each instance runs in a temporary directory of its own (ArduPilot writes
``eeprom.bin`` and ``logs/`` into its working directory, PX4 its parameters and logs), under the watchdog
(:mod:`perimeter_mav.runner.watchdog`), so it ends with the process that started it whatever killed that;
its output goes to ``sitl.log`` in that directory.

Links. ArduPilot SITL's TCP ports listen on every interface; instead, SERIAL0 is set to
``udpclient:127.0.0.1:PORT`` and the runner listens there (``udpin:127.0.0.1:PORT``), and SERIAL1 the same
on a second port for a second ground station. PX4 sends its offboard link to ``127.0.0.1:14540 + N``.
Homes: ArduPilot ``--home LAT,LON,ALT,HDG``; PX4 SIH ``PX4_HOME_LAT`` / ``_LON`` / ``_ALT``
(``SIH_LOC_LAT0`` ...).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from perimeter_mav.runner.processes import SimStartError, VehicleProcess

PX4_OFFBOARD_BASE_PORT = 14540
# PX4 SITL instance N binds these UDP ports (px4-rc.mavlink): GCS link, offboard link, payload, gimbal, SIH
PX4_LOCAL_BASE_PORTS = (18570, 14580, 14280, 13030, 19450)
PX4_SIMULATOR_BASE_PORT = 4560  # simulator_mavlink connects to TCP 4560 + N (an external physics listens)
ARDUPILOT_JSON_BASE_PORT = 9002  # --model JSON sends its servo packets to UDP 9002 + 10 N
#: --model JSON: the physics paces the firmware (it waits for every state); SITL's own pacing stays out of
#: the way, and its clocks start at a fixed UTC so that runs repeat
JSON_SPEEDUP = 1000.0
START_TIME_UNIX_S = 1_700_000_000


class SitlBuildError(SimStartError):
    """A SITL build directory that lacks what is needed; names what is missing and what is accepted."""


@dataclass(frozen=True, slots=True)
class ArduPilotBuild:
    """An ArduPilot source tree with ``build/sitl/bin/arducopter`` and ``ardurover`` built."""

    root: Path

    @property
    def copter(self) -> Path:
        """The ArduCopter SITL binary."""
        return self.root / "build" / "sitl" / "bin" / "arducopter"

    @property
    def rover(self) -> Path:
        """The Rover SITL binary."""
        return self.root / "build" / "sitl" / "bin" / "ardurover"

    def defaults(self, vehicle: str) -> Path:
        """The default parameter file SITL is started with (``Tools/autotest/default_params``)."""
        return self.root / "Tools" / "autotest" / "default_params" / f"{vehicle}.parm"

    @classmethod
    def find(cls, path: str | Path) -> ArduPilotBuild:
        """The build at ``path`` (the source tree's root); SitlBuildError if something is missing."""
        root = Path(path).expanduser().resolve()
        build = cls(root)
        for need in (build.copter, build.rover, build.defaults("copter"), build.defaults("rover")):
            if not need.is_file():
                raise SitlBuildError(
                    f"ArduPilot build {root}: {need.relative_to(root) if need.is_relative_to(root) else need} "
                    "is missing (accepted: an ArduPilot source tree after './waf configure --board sitl' and "
                    "'./waf copter rover')"
                )
        return build


@dataclass(frozen=True, slots=True)
class PX4Build:
    """A PX4-Autopilot source tree after ``make px4_sitl_default``."""

    root: Path

    @property
    def binary(self) -> Path:
        """The px4 binary."""
        return self.root / "build" / "px4_sitl_default" / "bin" / "px4"

    @property
    def etc(self) -> Path:
        """Its ROMFS (``-d`` argument)."""
        return self.root / "build" / "px4_sitl_default" / "etc"

    @classmethod
    def find(cls, path: str | Path) -> PX4Build:
        """The build at ``path`` (the source tree's root); SitlBuildError if something is missing."""
        root = Path(path).expanduser().resolve()
        build = cls(root)
        for need in (build.binary, build.etc / "init.d-posix" / "rcS"):
            if not need.exists():
                raise SitlBuildError(
                    f"PX4 build {root}: {need} is missing "
                    "(accepted: a PX4-Autopilot source tree after 'make px4_sitl_default')"
                )
        return build


@dataclass(slots=True)
class SitlProcess(VehicleProcess):
    """A real SITL instance under the watchdog, in a temporary working directory."""

    endpoint: str = ""
    second_endpoint: str = ""  # a second ground station's link, where the stack offers one
    workdir: tempfile.TemporaryDirectory[str] | None = None
    log: Path = field(default_factory=Path)
    ready_line: str = ""

    @property
    def url(self) -> str:
        """The endpoint the runner uses (udpin: the SITL sends to us)."""
        return self.endpoint

    def stop(self, timeout_s: float = 8.0, sig: int = signal.SIGTERM) -> int | None:
        """Stop the watchdog (it stops the SITL's process group), then remove the working directory."""
        code = VehicleProcess.stop(self, timeout_s, sig)
        if self.workdir is not None:
            with contextlib.suppress(OSError):
                self.workdir.cleanup()
        return code

    def tail(self, lines: int = 15) -> str:
        """The last lines the SITL printed (for error messages)."""
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _ports_free(ports: list[int], kind: int) -> bool:
    for port in ports:
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("0.0.0.0", port))
            except OSError:
                return False
    return True


def _watched(
    name: str, cmd: list[str], cwd: Path, env: dict[str, str] | None = None
) -> tuple[subprocess.Popen[str], Path]:
    log = cwd / "sitl.log"
    out = log.open("w")
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "perimeter_mav.runner.watchdog", "--cwd", str(cwd), "--", *cmd],
            stdin=subprocess.PIPE,
            stdout=out,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
            start_new_session=True,
        )
    finally:
        out.close()
    return proc, log


def start_ardupilot(
    name: str,
    build: ArduPilotBuild,
    *,
    vehicle: Literal["copter", "rover"],
    instance: int,
    home: str,
    speedup: float = 1.0,
    sysid: int | None = None,
    params: dict[str, float] | None = None,
    serial0_port: int | None = None,
    json_physics: bool = False,
    extra_defaults: Sequence[Path] = (),
) -> SitlProcess:
    """Start ArduCopter or Rover SITL instance ``instance`` (``-I N``) at ``home`` ("LAT,LON,ALT,HDG").

    SERIAL0 sends to ``127.0.0.1:serial0_port`` (default: a free port), SERIAL1 to another free port
    (``second_endpoint``, for a second ground station). ``json_physics``: ``--model JSON:127.0.0.1``, an
    external physics on UDP 9002 + 10 N (perimeter-sim ``--physics-for ardupilot-json``, started first),
    which paces the firmware (``speedup`` is then ignored) from a fixed ``--start-time``.
    ``extra_defaults``: parameter files loaded after the stack's own defaults (the project's airframe).
    """
    work = tempfile.TemporaryDirectory(prefix=f"perimeter-ardupilot-{name}-")
    cwd = Path(work.name)
    port0 = serial0_port if serial0_port is not None else free_udp_port()
    port1, port2 = free_udp_port(), free_udp_port()
    defaults = [str(build.defaults(vehicle)), *(str(Path(p).resolve()) for p in extra_defaults)]
    if params:
        extra = cwd / "extra.parm"
        extra.write_text("".join(f"{k} {v:g}\n" for k, v in params.items()))
        defaults.append(str(extra))
    binary = build.copter if vehicle == "copter" else build.rover
    model = "JSON:127.0.0.1" if json_physics else "+" if vehicle == "copter" else "rover"
    cmd = [
        str(binary),
        "--model",
        model,
        "--speedup",
        f"{JSON_SPEEDUP if json_physics else speedup:g}",
        "-I",
        str(instance),
        "--home",
        home,
        "--defaults",
        ",".join(defaults),
        "-w",
        "--serial0",
        f"udpclient:127.0.0.1:{port0}",
        "--serial1",
        f"udpclient:127.0.0.1:{port1}",
        "--serial2",  # not a listening TCP port on every interface (its default)
        f"udpclient:127.0.0.1:{port2}",
    ]
    if sysid is not None:
        cmd += ["--sysid", str(sysid)]
    if json_physics:
        cmd += ["--start-time", str(START_TIME_UNIX_S)]
    proc, log = _watched(name, cmd, cwd)
    how = "on perimeter-sim's physics (JSON)" if json_physics else f"x{speedup:g}"
    sp = SitlProcess(
        name,
        proc,
        endpoint=f"udpin:127.0.0.1:{port0}",
        second_endpoint=f"udpin:127.0.0.1:{port1}",
        workdir=work,
        log=log,
        ready_line=f"ArduPilot {vehicle} SITL -I{instance} {how} in {cwd}",
    )
    _check_started(sp)
    return sp


def start_px4(
    name: str,
    build: PX4Build,
    *,
    model: Literal["quad", "rover"],
    instance: int,
    home: tuple[float, float, float],
    speedup: float = 1.0,
) -> SitlProcess:
    """Start PX4 SITL with SIH (``sihsim_quadx`` or ``sihsim_rover_ackermann``) instance ``instance``."""
    port = _check_px4_ports(name, instance)
    work = tempfile.TemporaryDirectory(prefix=f"perimeter-px4-{name}-")
    cwd = Path(work.name)
    env = dict(os.environ)
    env.update(
        PX4_SIMULATOR="sihsim",
        PX4_SIM_MODEL="sihsim_quadx" if model == "quad" else "sihsim_rover_ackermann",
        PX4_HOME_LAT=f"{home[0]:.9f}",
        PX4_HOME_LON=f"{home[1]:.9f}",
        PX4_HOME_ALT=f"{home[2]:.3f}",
    )
    if speedup != 1.0:
        env["PX4_SIM_SPEED_FACTOR"] = f"{speedup:g}"
    ready = f"PX4 SIH {env['PX4_SIM_MODEL']} -i {instance} x{speedup:g} in {cwd}"
    return _launch_px4(name, build, build.etc, instance, port, work, env, ready)


def _launch_px4(
    name: str,
    build: PX4Build,
    etc: Path,
    instance: int,
    port: int,
    work: tempfile.TemporaryDirectory[str],
    env: dict[str, str],
    ready_line: str,
) -> SitlProcess:
    """``px4 -i N -d ETC`` in ``work`` under the watchdog; the runner listens on its offboard ``port``."""
    cwd = Path(work.name)
    cmd = [str(build.binary), "-i", str(instance), "-d", str(etc)]
    proc, log = _watched(name, cmd, cwd, env)
    sp = SitlProcess(
        name,
        proc,
        endpoint=f"udpin:127.0.0.1:{port}",
        # the GCS link: it answers whoever writes to its local port (QGroundControl's side, 14550, stays free)
        second_endpoint=f"udpout:127.0.0.1:{PX4_LOCAL_BASE_PORTS[0] + instance}",
        workdir=work,
        log=log,
        ready_line=ready_line,
    )
    _check_started(sp)
    return sp


def _check_px4_ports(name: str, instance: int) -> int:
    """PX4 instance ``instance``'s UDP ports are free (SimStartError naming them); its offboard port."""
    port = PX4_OFFBOARD_BASE_PORT + instance
    if not _ports_free([port], socket.SOCK_DGRAM):
        raise SimStartError(f"{name}: UDP port {port} (PX4 instance {instance}'s offboard link) is in use")
    busy = [b + instance for b in PX4_LOCAL_BASE_PORTS if not _ports_free([b + instance], socket.SOCK_DGRAM)]
    if busy:
        raise SimStartError(f"{name}: UDP ports {busy} (PX4 instance {instance}'s own links) are in use")
    return port


def px4_model_name(airframe: Path) -> str:
    """The ``PX4_SIM_MODEL`` that selects an airframe file ``NNNN_name``: ``name``."""
    number, sep, model = airframe.name.partition("_")
    if not (sep and number.isdigit() and model):
        raise SitlBuildError(
            f"PX4 airframe {airframe}: accepted a file named NUMBER_MODEL (e.g. 24001_none_quad)"
        )
    return model


def start_px4_hil(name: str, build: PX4Build, *, airframe: Path, instance: int) -> SitlProcess:
    """Start PX4 SITL instance ``instance`` on an external physics (``simulator_mavlink``, TCP 4560 + N).

    The physics (perimeter-sim ``--physics-for px4-hil``) must listen already. ``airframe``: the project's
    airframe file, installed into a copy of the build's ROMFS in the instance's directory (PX4 looks for
    airframes only there) and selected with ``PX4_SIM_MODEL``; ``PX4_SIMULATOR`` is left unset (``sihsim``
    would start PX4's own physics) and no other ``PX4_*`` variable of this environment is passed on.
    """
    port = _check_px4_ports(name, instance)
    model = px4_model_name(airframe)
    work = tempfile.TemporaryDirectory(prefix=f"perimeter-px4-{name}-")
    cwd = Path(work.name)
    try:
        etc = cwd / "etc"
        shutil.copytree(build.etc, etc, symlinks=True)
        shutil.copy(airframe, etc / "init.d-posix" / "airframes" / airframe.name)
    except OSError as exc:
        work.cleanup()
        raise SitlBuildError(
            f"{name}: cannot install the airframe {airframe} into a copy of {build.etc}: {exc}"
        ) from exc
    env = {k: v for k, v in os.environ.items() if not k.startswith("PX4_")}
    env["PX4_SIM_MODEL"] = model
    ready = f"PX4 {model} -i {instance} on perimeter-sim's physics (simulator_mavlink) in {cwd}"
    return _launch_px4(name, build, etc, instance, port, work, env, ready)


def _check_started(sp: SitlProcess, settle_s: float = 0.5) -> None:
    """The binary did not exit at once (a missing library, a bad option, a port in use)."""
    deadline = time.monotonic() + settle_s
    while time.monotonic() < deadline:
        if sp.proc.poll() is not None:
            tail = sp.tail()
            sp.stop()
            raise SimStartError(f"{sp.name}: the SITL exited at once (code {sp.proc.returncode}):\n{tail}")
        time.sleep(0.05)


def free_px4_instance(first: int = 0, *, simulator_port: bool = False) -> int:
    """A PX4 SITL instance number whose UDP ports (offboard 14540 + N and its own, above) are free.

    ``simulator_port``: TCP 4560 + N too (an external physics listens there).
    """
    for n in range(first, first + 10):  # from the 11th on, PX4 shares one offboard port
        ports = [PX4_OFFBOARD_BASE_PORT + n, *(b + n for b in PX4_LOCAL_BASE_PORTS)]
        tcp = [PX4_SIMULATOR_BASE_PORT + n] if simulator_port else []
        if _ports_free(ports, socket.SOCK_DGRAM) and _ports_free(tcp, socket.SOCK_STREAM):
            return n
    raise SimStartError("no free PX4 SITL instance number among the first 10")


def free_instance(first: int = 0, *, base_ports: tuple[int, ...] = (5760, 5762, 5763, 5501)) -> int:
    """An ArduPilot instance number whose fixed ports (5760 + 10 N, ..., RC in 5501 + 10 N) are free.

    The first three are TCP, the rest UDP (``--model JSON``: add 9002, the physics' port).
    """
    for n in range(first, first + 50):
        tcp = [p + 10 * n for p in base_ports[:3]]
        udp = [p + 10 * n for p in base_ports[3:]]
        if _ports_free(tcp, socket.SOCK_STREAM) and _ports_free(udp, socket.SOCK_DGRAM):
            return n
    raise SimStartError("no free ArduPilot SITL instance number among the first 50")
