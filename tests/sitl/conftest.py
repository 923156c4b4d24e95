"""Real SITL builds for the ``sitl`` tests: named by environment variables, skipped with a reason otherwise.

    PMAV_ARDUPILOT_SITL=/path/to/ardupilot   (after ./waf configure --board sitl && ./waf copter rover)
    PMAV_PX4_SITL=/path/to/PX4-Autopilot     (after make px4_sitl_default)

docs/runner.md says how to build them. Every instance a test starts is stopped afterwards.
"""

from __future__ import annotations

import os

import pytest

from perimeter_mav.runner.sitl import ArduPilotBuild, PX4Build, SitlBuildError


def _build(env: str, kind: type[ArduPilotBuild] | type[PX4Build]):  # -> build
    path = os.environ.get(env)
    if not path:
        pytest.skip(f"{env} is not set: no real SITL build to fly (see docs/runner.md to build one)")
    try:
        return kind.find(path)
    except SitlBuildError as exc:
        pytest.skip(f"{env}={path} is not a usable build: {exc}")


@pytest.fixture(scope="session")
def ardupilot_build() -> ArduPilotBuild:
    """The ArduPilot SITL build (skips the test without one)."""
    return _build("PMAV_ARDUPILOT_SITL", ArduPilotBuild)


@pytest.fixture(scope="session")
def px4_build() -> PX4Build:
    """The PX4 SITL build (skips the test without one)."""
    return _build("PMAV_PX4_SITL", PX4Build)


@pytest.fixture
def sitl_procs():
    """A list the test appends its SitlProcess objects to; all are stopped at teardown."""
    procs: list = []
    try:
        yield procs
    finally:
        for p in reversed(procs):
            p.stop()
