"""The numba cache guard finds every kernel module by itself and refuses kernels it cannot see."""

import importlib
import pkgutil
from pathlib import Path

import numba
import pytest

import sim
from sim.dynamics import jitcache


def _sim_modules():
    skip = ("sim.__main__", "sim.mavlink_io", "sim.autopilot")  # servers and CLI: no kernels, heavy imports
    for info in pkgutil.walk_packages(sim.__path__, "sim."):
        if not info.name.startswith(skip) and not info.name.endswith(("crosscheck", "bench")):
            yield importlib.import_module(info.name)


def test_every_compiled_function_lives_in_a_scanned_source():
    seen = set()
    for mod in _sim_modules():
        for obj in vars(mod).values():
            if isinstance(obj, numba.core.registry.CPUDispatcher):
                src = Path(obj.py_func.__code__.co_filename).resolve()
                assert src in jitcache.KERNEL_SOURCES, f"{obj.py_func.__qualname__} in {src}"
                seen.add(src)
    names = {str(p.relative_to(jitcache.SIM_DIR)) for p in seen}
    # the kernel the hand-kept list used to miss, and the rotation helpers
    assert {"jsbsim/frames.py", "rotation.py", "control/quad.py", "dynamics/native_quad.py"} <= names


def test_scan_matches_a_plain_text_search():
    expect = {
        p.resolve()
        for p in jitcache.SIM_DIR.rglob("*.py")
        if "__pycache__" not in p.parts
        and p.resolve() != Path(jitcache.__file__).resolve()
        and any(m in p.read_text() for m in ("@kernel", "numba.njit", jitcache.SOURCE_MARKER))
    }
    assert set(jitcache.kernel_sources()) == expect


def test_kernel_outside_the_scanned_sources_is_refused():
    def f(x):
        return x + 1.0

    with pytest.raises(jitcache.KernelRegistryError, match="not among the scanned kernel sources"):
        jitcache.kernel(f)


def test_changed_source_drops_cached_machine_code(tmp_path, monkeypatch):
    src = tmp_path / "mod.py"
    src.write_text("@kernel\ndef f(): pass\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    monkeypatch.setattr(jitcache, "SIM_DIR", tmp_path)
    monkeypatch.setattr(jitcache, "KERNEL_SOURCES", (src,))
    monkeypatch.setattr(jitcache, "_STAMP", cache / "numba-kernels.sha256")
    stale = [cache / "mod.f-1.py311.nbi", cache / "mod.f-1.py311.1.nbc"]
    for f in stale:
        f.write_bytes(b"x")
    assert jitcache.ensure_fresh_cache() is True
    assert not any(f.exists() for f in stale)
    for f in stale:
        f.write_bytes(b"x")
    assert jitcache.ensure_fresh_cache() is False  # unchanged: the cache is kept
    assert all(f.exists() for f in stale)
    src.write_text("@kernel\ndef f(): return 1\n")
    assert jitcache.ensure_fresh_cache() is True
    assert not any(f.exists() for f in stale)
