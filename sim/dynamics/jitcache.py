"""Keep numba's on-disk cache (``cache=True``) honest across modules.

Numba keys a cached function on its own source file only. A kernel that calls (and so inlines) a jitted
function from another module, or reads its module-level layout constants, keeps running the old machine
code after that other module changes. Importing this module checks one digest over all the kernel
sources and, when it changed, deletes their cached machine code so numba recompiles. It runs once per
process, at first import, before any kernel is called; without write access it does nothing.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

_SIM = Path(__file__).resolve().parent.parent
KERNEL_SOURCES = (
    _SIM / "dynamics" / "quadrotor.py",
    _SIM / "dynamics" / "rover.py",
    _SIM / "control" / "position.py",
    _SIM / "control" / "so3.py",
    _SIM / "control" / "rover.py",
    _SIM / "models.py",
)
_STAMP = _SIM / "__pycache__" / "numba-kernels.sha256"


def kernel_digest() -> str:
    """SHA-256 (hex) over the source bytes of every module that defines numba kernels."""
    h = hashlib.sha256()
    for src in KERNEL_SOURCES:
        h.update(src.name.encode())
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
