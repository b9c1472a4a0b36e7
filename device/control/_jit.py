"""Compilation of the 1 kHz step functions.

Every step function of the control stack and the emulator's plant is plain scalar Python
(floats, tuples, ``NamedTuple`` records) so that one source serves three uses: the readable
reference of the DSP firmware, host-side analysis, and the emulator's 1 kHz loop compiled to
machine code by numba (``nopython`` mode, cached on disk). Setting the environment variable
``NUMBA_DISABLE_JIT=1`` runs the very same functions as interpreted Python.

numba's disk cache only notices edits to the file of the function it caches, not to the
functions it calls from other files; the cache therefore lives in a directory named by a hash
of every source file that compiled code is built from, so any edit starts a fresh cache.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., object])

_DEVICE = Path(__file__).resolve().parent.parent
# The files compiled code is built from (the emulator's server and transports are not).
_SOURCES = (
    "contract.py",
    "control",
    "kinematics/scalar.py",
    "emulator/linkage.py",
    "emulator/plant.py",
    "emulator/firmware.py",
)
_STALE_S = 3600.0  # cache directories of other source versions unused this long are removed


def _source_hash() -> str:
    h = hashlib.sha1()
    for name in _SOURCES:
        path = _DEVICE / name
        for file in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            h.update(file.name.encode())
            h.update(file.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> Path:
    root = _DEVICE / "__pycache__" / "numba"
    here = root / _source_hash()
    now = time.time()
    for old in root.glob("*") if root.is_dir() else []:
        if old != here and now - old.stat().st_mtime > _STALE_S:
            shutil.rmtree(old, ignore_errors=True)
    return here


if not os.environ.get("NUMBA_CACHE_DIR"):
    setattr(numba.config, "CACHE_DIR", str(_cache_dir()))  # noqa: B010


def kernel(fn: F) -> F:
    """Compile ``fn`` as a nopython, disk-cached numba function (identity when JIT is off)."""
    return cast(F, numba.njit(cache=True, nogil=True)(fn))


class DirectCall:
    """Call a kernel through numba's compiled entry point once it has one signature.

    numba types every argument on every call to pick an overload; for the twin's records
    (dozens of ``NamedTuple`` fields) that costs more than the 1 kHz work itself. After the
    first, dispatched call, and only while the kernel has a single compiled signature, calls
    go straight to that entry point (about 4x less overhead). With JIT disabled it is a plain
    call.
    """

    def __init__(self, fn: Callable[..., object]) -> None:
        self._fn = fn
        self._entry: Callable[..., object] | None = None

    def __call__(self, *args: object) -> object:
        if self._entry is not None:
            return self._entry(*args)
        out = self._fn(*args)
        overloads = getattr(self._fn, "overloads", None)
        if overloads is not None and len(overloads) == 1:
            self._entry = next(iter(overloads.values())).entry_point
        return out
