"""The ``kernel`` decorator, and keeping numba's on-disk cache (``cache=True``) honest across modules.

Every compiled function of the simulator is declared with :func:`kernel` (``numba.njit(cache=True)``).
Numba keys a cached function on its own source file only: a kernel that calls (and so inlines) a
jitted function from another module, or bakes in another module's layout constants, would keep
running the old machine code after that other module changes. So on first import this module hashes
the sources of every kernel module of the ``sim`` package and, when that digest changed, deletes
their cached machine code so numba recompiles. Without write access it does nothing.

The kernel modules are not listed by hand: :func:`kernel_sources` finds them by scanning the package
for the decorator (``@kernel``; also a bare ``numba.njit``, or the marker comment
:data:`SOURCE_MARKER` in a module whose constants kernels read without defining kernels itself), and
:func:`kernel` refuses a function whose file that scan did not find, so no kernel can be missed.
"""

from __future__ import annotations

import hashlib
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba

__all__ = [
    "SOURCE_MARKER",
    "KernelRegistryError",
    "ensure_fresh_cache",
    "kernel",
    "kernel_digest",
    "kernel_sources",
]

SIM_DIR = Path(__file__).resolve().parent.parent
SOURCE_MARKER = "jitcache: kernel source"  # for a module whose constants kernels read, without kernels
_MARKERS = (b"@kernel", b"numba.njit", SOURCE_MARKER.encode())
_THIS = Path(__file__).resolve()
_STAMP = SIM_DIR / "__pycache__" / "numba-kernels.sha256"

F = TypeVar("F", bound=Callable[..., Any])


class KernelRegistryError(RuntimeError):
    """A kernel was defined in a file the cache guard does not scan (outside ``sim/``, or not by ``@kernel``)."""


def _scan() -> tuple[Path, ...]:
    found = []
    for path in sorted(SIM_DIR.rglob("*.py")):
        if "__pycache__" in path.parts or path == _THIS:
            continue
        try:
            text = path.read_bytes()
        except OSError:
            continue
        if any(m in text for m in _MARKERS):
            found.append(path)
    return tuple(found)


KERNEL_SOURCES: tuple[Path, ...] = _scan()


def kernel_sources() -> tuple[Path, ...]:
    """Every module of the ``sim`` package that defines numba kernels (found by scanning; sorted)."""
    return KERNEL_SOURCES


def kernel(fn: F) -> F:
    """``numba.njit(cache=True)``, for a function in a module the cache guard scans (else KernelRegistryError)."""
    src = inspect.getsourcefile(fn)
    if src is None or Path(src).resolve() not in KERNEL_SOURCES:
        raise KernelRegistryError(
            f"kernel {fn.__qualname__} in {src!r}: not among the scanned kernel sources under {SIM_DIR} "
            "(declare kernels with '@kernel' in a module of the sim package)"
        )
    return cast(F, numba.njit(cache=True)(fn))


def python_impl(fn: F) -> F:
    """The plain-Python function behind a kernel (numba's ``py_func``): the same source, run by CPython.

    For small helpers called from Python (a rotation of one state), where numba's dispatch costs more
    than the arithmetic; the operations are the kernel's, so are the results.
    """
    return cast(F, getattr(fn, "py_func", fn))


def kernel_digest() -> str:
    """SHA-256 (hex) over the names and source bytes of every kernel module."""
    h = hashlib.sha256()
    for src in KERNEL_SOURCES:
        h.update(str(src.relative_to(SIM_DIR)).encode())
        h.update(src.read_bytes())
    return h.hexdigest()


def ensure_fresh_cache() -> bool:
    """Delete the kernels' numba cache files if any kernel source changed; return True if it did."""
    try:
        digest = kernel_digest()
        if _STAMP.exists() and _STAMP.read_text().strip() == digest:
            return False
        for src in KERNEL_SOURCES:
            cache_dir = src.parent / "__pycache__"
            for pattern in (f"{src.stem}.*.nbi", f"{src.stem}.*.nbc"):
                for f in cache_dir.glob(pattern):
                    f.unlink(missing_ok=True)
        _STAMP.parent.mkdir(exist_ok=True)
        _STAMP.write_text(digest + "\n")
        return True
    except OSError:
        return False


ensure_fresh_cache()
