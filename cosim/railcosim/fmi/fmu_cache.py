"""Built FMUs, reused across runs: a content-addressed cache beside the Green's functions.

A build is named by what goes into it (``build.stamp``: the case's tables, the versions and the
FMUs' source files) and lives in ``<cache>/fmus/<kind>-<stamp>/`` (``<cache>``: CURVEDRAIL_CACHE or
~/.cache/curvedrail, as the Green's functions), with each FMU unpacked once beside it
(``unpacked/<file stem>/``), which the master loads from without extracting again. A result folder
gets hard links to the FMUs and the SSP archive (no copy; skipped where the file system has none).
Builds are made in a temporary folder and renamed into place, so concurrent runs (sweep workers)
never see half a build; the most recently used :data:`KEEP` builds are kept (older ones once
unused for an hour).
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
import zipfile
from pathlib import Path
from typing import Callable

#: Builds kept in the cache (the least recently used beyond this are removed once unused for GRACE_S).
KEEP = 8
GRACE_S = 3600.0
#: Marker of a completely unpacked FMU (railcosim.fmi.Slave.load then does not extract it again).
UNPACKED = ".unpacked-complete"


def root() -> Path:
    from curvedrail import greens

    return greens.cache_dir() / "fmus"


def cached(kind: str, stamp: str, build: Callable[[Path], dict]) -> dict[str, Path]:
    """The build ``kind-stamp`` from the cache, made by ``build(folder)`` (returning name -> path
    of the files it wrote into folder) if it is not there yet."""
    folder = root() / f"{kind}-{stamp}"
    index = folder / "build.json"
    if not index.exists():
        folder.parent.mkdir(parents=True, exist_ok=True)
        with _lock(folder.parent / f".{folder.name}.lock"):    # one build at a time (sweep workers)
            if not index.exists():
                _build_into(folder, build)
        _prune(folder)
    os.utime(index)                      # most recently used
    return {k: folder / v for k, v in json.loads(index.read_text()).items()}


@contextlib.contextmanager
def _lock(path: Path):
    import fcntl

    with open(path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _build_into(folder: Path, build):
    """``build`` into a temporary folder beside ``folder``, then renamed into place."""
    tmp = folder.parent / f".{folder.name}.{os.getpid()}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        built = build(tmp)
        (tmp / "build.json").write_text(json.dumps({k: Path(v).name for k, v in built.items() if v is not None}))
        os.rename(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _prune(keep: Path):
    """Remove the least recently used builds beyond KEEP, but none used within GRACE_S (a run may
    still be loading from it)."""
    builds = sorted((p for p in root().iterdir() if p.is_dir() and (p / "build.json").exists() and p != keep),
                    key=lambda p: (p / "build.json").stat().st_mtime, reverse=True)
    now = time.time()
    for old in builds[KEEP - 1:]:
        if now - (old / "build.json").stat().st_mtime > GRACE_S:
            shutil.rmtree(old, ignore_errors=True)


def unpacked(fmu: Path) -> Path:
    """The folder where the cached ``fmu`` is unpacked (once, atomically)."""
    fmu = Path(fmu)
    dst = fmu.parent / "unpacked" / fmu.stem
    if not (dst / UNPACKED).exists():
        tmp = dst.parent / f".{dst.name}.{os.getpid()}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        with zipfile.ZipFile(fmu) as z:
            z.extractall(tmp)
        (tmp / UNPACKED).write_text(str(time.time()))
        try:
            os.rename(tmp, dst)
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)
            if not (dst / UNPACKED).exists():
                raise
    return dst


def link_into(paths: dict[str, Path], folder: Path) -> dict[str, Path]:
    """Hard links of the files in ``paths`` in ``folder`` (those the file system cannot link are
    left out); returns name -> link."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, src in paths.items():
        dst = folder / Path(src).name
        try:
            if dst.exists():
                dst.unlink()
            os.link(src, dst)
            out[name] = dst
        except OSError:
            pass
    return out
