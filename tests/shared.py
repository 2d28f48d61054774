"""A session fixture's value made once for all pytest-xdist workers of a run.

``pytest -n 2`` gives each worker its own session, so a session-scoped fixture used by
test files on both workers would run twice. :func:`once` runs it in the first worker
that needs it, under a lock in the run's shared temporary directory; a worker that
needs it later (or meanwhile: it waits) loads the pickled value, and the simulator
starts made for it count as its own (:func:`simguard.replay`), so the simulator guard
sees what the fixture ran. Without xdist it just makes the value.
"""

from __future__ import annotations

import fcntl
import os
import pickle
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import pytest
import simguard

T = TypeVar("T")


def once(factory: pytest.TempPathFactory, name: str, make: Callable[[Path], T]) -> T:
    """``make(folder)`` once per run; its value (picklable), the same in every worker.

    ``folder`` is a new directory in the run's shared temporary directory. A ``make``
    that raises leaves nothing shared: the next worker that needs the value tries again.
    """
    base = factory.getbasetemp()
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return make(Path(tempfile.mkdtemp(prefix=f"{name}-", dir=base)))
    root = base.parent  # popen-gwN/ of each worker lies in it
    done = root / f"{name}.pickle"
    with open(root / f"{name}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if done.is_file():
            value, starts = pickle.loads(done.read_bytes())
            simguard.replay(starts)
            return value
        offset = simguard.log_offset()
        value = make(Path(tempfile.mkdtemp(prefix=f"{name}-", dir=root)))
        part = done.with_suffix(".part")
        part.write_bytes(pickle.dumps((value, simguard.starts_since(offset))))
        part.replace(done)
        return value
