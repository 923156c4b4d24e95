"""The top-level packages depend on each other one way (docs/architecture.md, "Layers and arrows").

Every import is counted, lazy ones inside functions too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def imports_of(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def modules(package: str) -> list[Path]:
    return sorted((REPO / package).rglob("*.py"))


def _top(name: str) -> str:
    return name.split(".", 1)[0]


@pytest.mark.parametrize("path", modules("perimeter_mav"), ids=lambda p: str(p.relative_to(REPO)))
def test_library_imports_neither_the_simulator_nor_the_missions(path):
    if path.name == "cli.py" and path.parent.name == "perimeter_mav":
        return  # the composition root of the commands: the one place allowed to reach above
    bad = sorted(m for m in imports_of(path) if _top(m) in ("sim", "mission", "tools", "tests"))
    assert not bad, f"{path.relative_to(REPO)} imports {bad}"


ALLOWED_FROM_LIBRARY = {
    "perimeter_mav",
    "perimeter_mav.geo",
    "perimeter_mav.mavwire",
    "perimeter_mav.mavcodec",
}


@pytest.mark.parametrize("path", modules("sim"), ids=lambda p: str(p.relative_to(REPO)))
def test_simulator_is_a_standalone_vehicle(path):
    """sim imports only the three small modules both sides of the wire share (no runner, no strategy)."""
    found = imports_of(path)
    bad = sorted(m for m in found if _top(m) == "perimeter_mav" and m not in ALLOWED_FROM_LIBRARY)
    bad += sorted(m for m in found if _top(m) in ("mission", "tools", "tests"))
    assert not bad, f"{path.relative_to(REPO)} imports {bad}"


@pytest.mark.parametrize("path", modules("mission"), ids=lambda p: str(p.relative_to(REPO)))
def test_missions_sit_on_top_but_below_the_command_line(path):
    bad = sorted(m for m in imports_of(path) if m == "perimeter_mav.cli" or _top(m) in ("tools", "tests"))
    assert not bad, f"{path.relative_to(REPO)} imports {bad}"
