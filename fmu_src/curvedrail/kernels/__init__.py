"""Compiled kernels (numba), loaded on first use, with the numpy code as the fallback.

numba caches compiled machine code next to the source file, keyed by the file's path and
modification time. Inside an FMU the package lives in a folder that the importer extracts
anew for every run, so that cache would never be hit and each run would compile again (about
2 s per kernel). The kernel modules are therefore imported from a copy in the user cache
(``<jit cache>/curvedrail_<name>_<hash of the source>.py``, written once, atomically): the path
and stamp stay the same across processes, FMU extractions and sweep workers, so the kernels are
compiled once per machine and source version.

``CURVEDRAIL_JIT=0`` (or numba not installed, or a failed compilation) selects the numpy code.
"""
from __future__ import annotations

from .._copies import with_copies

__path__ = with_copies(__path__, __name__)   # every FMU's copy (curvedrail._copies)

import hashlib
import importlib.util
import os
import sys
from pathlib import Path

_loaded: dict = {}
#: Why the kernels are not used (None while they are, or before the first use).
reason_unavailable: str | None = None


def _cache_root() -> Path:
    """``$CURVEDRAIL_JIT_CACHE``, else ~/.cache/curvedrail/jit (not under CURVEDRAIL_CACHE, which
    tests and sweeps point at fresh folders for Green's functions: the kernels are the same)."""
    return Path(os.environ.get("CURVEDRAIL_JIT_CACHE", Path.home() / ".cache" / "curvedrail" / "jit"))


def load(name: str):
    """The compiled kernel module ``curvedrail.kernels.<name>`` (imported from its cached copy), or None
    for the numpy fallback."""
    global reason_unavailable
    if name in _loaded:
        return _loaded[name]
    mod = None
    if os.environ.get("CURVEDRAIL_JIT", "1") == "0":
        reason_unavailable = "CURVEDRAIL_JIT=0"
    else:
        try:
            import numba  # noqa: F401
        except ImportError:
            reason_unavailable = "numba is not installed"
        else:
            try:
                mod = _import_cached_copy(name)
            except Exception as exc:   # an unwritable cache, a numba problem: numpy still works
                reason_unavailable = f"{type(exc).__name__}: {exc}"
                mod = None
    _loaded[name] = mod
    return mod


def _import_cached_copy(name: str):
    files = [f for f in (Path(d) / f"{name}.py" for d in __path__) if f.is_file()]
    if not files:
        raise FileNotFoundError(f"kernel module {name}.py in none of {list(__path__)}")
    src = files[0].read_bytes()
    digest = hashlib.sha256(src).hexdigest()[:16]
    root = _cache_root()
    root.mkdir(parents=True, exist_ok=True)
    modname = f"curvedrail_{name.lstrip('_')}_{digest}"
    path = root / f"{modname}.py"
    if not path.exists() or path.read_bytes() != src:
        tmp = root / f"{modname}.{os.getpid()}.tmp"
        tmp.write_bytes(src)
        os.replace(tmp, path)          # same content from any writer: the race is harmless
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    try:
        spec.loader.exec_module(mod)
        mod.warm_up()                  # compile (or load the machine code) now, not in a first step
    except BaseException:
        del sys.modules[modname]
        raise
    return mod
