"""Suite-wide set-up.

Every test module starts with the objects alive so far moved out of the cyclic garbage
collector's reach (``gc.collect()`` then ``gc.freeze()``), as ``exohand serve`` does at
start-up (``app/cli.py:freeze_startup_heap``). Many tests run the service, its drivers and
real-time boards in this one pytest process, whose heap grows with every module: a full
collection of ~300 000 objects took 175-220 ms here after a few modules, and it stops
every thread, the driver's heartbeat thread too, against the board's 0.25 s watchdog (a
clean-clone CI run saw one WATCHDOG abort of a board-process session, its fault frame lost
to the board's transmit backlog while the host read nothing). Frozen, a collection walks
only what the current module allocated.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from app.cli import freeze_startup_heap


@pytest.fixture(scope="module", autouse=True)
def _freeze_heap_per_module() -> Iterator[None]:
    freeze_startup_heap()
    yield
