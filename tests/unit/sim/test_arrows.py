"""The physics modules' imports point one way (docs/sim-physics.md, "Layout and boundaries")."""

import ast
from pathlib import Path

import pytest

SIM = Path(__file__).resolve().parents[3] / "sim"

# the physics modules and what each may NOT import (prefixes), every import counted, lazy ones too
FORBIDDEN = {
    "rotation.py": [
        "sim.control",
        "sim.dynamics.quadrotor",
        "sim.dynamics.native_quad",
        "sim.jsbsim",
        "sim.wind",
    ],
    "wind.py": ["sim."],  # a field: numpy and scipy only, no model
    "vehicle.py": ["sim."],
    "control/position.py": ["sim.control.quad", "sim.dynamics.native_quad", "sim.jsbsim", "sim.wind"],
    "control/so3.py": ["sim.control.quad", "sim.dynamics.native_quad", "sim.jsbsim", "sim.wind"],
    "control/quad.py": ["sim.dynamics.native_quad", "sim.jsbsim", "sim.wind", "sim.quad_vehicle"],
    "dynamics/quadrotor.py": ["sim.control", "sim.dynamics.native_quad", "sim.jsbsim", "sim.wind"],
    "dynamics/native_quad.py": ["sim.jsbsim", "sim.quad_vehicle"],
    "jsbsim/frames.py": ["sim.control", "sim.dynamics.quadrotor", "sim.dynamics.native_quad", "sim.wind"],
    "jsbsim/backend.py": ["sim.dynamics.native_quad", "sim.quad_vehicle"],
    "quad_vehicle.py": ["sim.dynamics.native_quad", "sim.jsbsim"],  # a plant comes in as an argument
    "rover_vehicle.py": ["sim.control.quad", "sim.dynamics.quadrotor", "sim.jsbsim", "sim.wind"],
}
NOBODY_IMPORTS = ["sim.models", "sim.autopilot", "sim.mavlink_io", "sim.clock", "sim.__main__"]


def imports_of(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return out


@pytest.mark.parametrize("rel", sorted(FORBIDDEN))
def test_module_imports_point_one_way(rel):
    found = imports_of(SIM / rel)
    bad = sorted(
        m for m in found for f in FORBIDDEN[rel] + NOBODY_IMPORTS if m == f.rstrip(".") or m.startswith(f)
    )
    assert not bad, f"sim/{rel} imports {bad}"


def test_no_import_cycle_among_the_physics_modules():
    mods = {("sim/" + rel)[:-3].replace("/", "."): SIM / rel for rel in FORBIDDEN}
    mods["sim.models"] = SIM / "models.py"
    graph = {m: {i for i in imports_of(p) if i in mods and i != m} for m, p in mods.items()}
    state: dict[str, int] = {}

    def visit(m, stack):
        if state.get(m) == 1:
            raise AssertionError(f"import cycle: {' -> '.join([*stack, m])}")
        if state.get(m) == 2:
            return
        state[m] = 1
        for n in sorted(graph[m]):
            visit(n, [*stack, m])
        state[m] = 2

    for m in sorted(graph):
        visit(m, [])
