"""The project's size rule: no class over 450 lines, no function over 80 (numba kernels and parsers aside).

``python tools/sizes.py [ROOT ...]`` (default perimeter_mav, sim, mission) lists every class over 450 lines and
every function over 80, with its decorators; the argument-parser declarations (``build_parser`` and the
like) and the ``@kernel`` numba kernels are the accepted exceptions. Exit status 0 always: a list to read.
"""

from __future__ import annotations

import ast
import pathlib
import sys

CLASS_MAX_LINES = 450
FUNCTION_MAX_LINES = 80


def offenders(root: str) -> list[str]:
    """One line per class or function over its limit below ``root``."""
    out: list[str] = []
    for p in sorted(pathlib.Path(root).rglob("*.py")):
        tree = ast.parse(p.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            n = (node.end_lineno or node.lineno) - node.lineno + 1
            if isinstance(node, ast.ClassDef) and n > CLASS_MAX_LINES:
                out.append(f"class {p}:{node.lineno} {node.name} {n}")
            elif not isinstance(node, ast.ClassDef) and n > FUNCTION_MAX_LINES:
                deco = [ast.unparse(d) for d in node.decorator_list]
                out.append(f"func  {p}:{node.lineno} {node.name} {n} {deco}")
    return out


def main(argv: list[str]) -> int:
    """Print the offenders of every root."""
    for root in argv or ["perimeter_mav", "sim", "mission"]:
        for line in offenders(root):
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
