"""Process-wide interpreter settings a fleet pass holds while it runs (one owner of both rules).

- **No cyclic garbage collection** (:func:`no_collection`). A fleet pass (``plan_fleet``, the deciding
  pass, ``simulate_fleet``) allocates a few hundred thousand long-lived containers — graph events,
  visit orders, each re-planned reference's knots — and CPython's full collections, triggered by
  that growth, traverse the whole heap each time: on ``fab-fleet-200`` a third of ``plan_fleet`` and
  a quarter of the deciding pass (docs/benchmarks.md). The passes build no reference cycles of their
  own (their objects are freed by reference counting), so nothing is lost by collecting after them.
- **A short GIL switch interval** (:func:`quick_handover`) while the deciding pass (Python, holding
  the GIL) overlaps the tracking threads (compiled, without the GIL): a tracking thread that needs
  the GIL back — to start a robot, or after the compiled loop returns — waits for the holder's
  switch interval, CPython's 5 ms by default, which is longer than the Python it then runs; 0.2 ms
  here.

Both are re-entrant and thread-safe: the setting holds while any pass of any thread runs, and is
back to what it was when the last one ends.
"""

from __future__ import annotations

import gc
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager

__all__ = ["no_collection", "quick_handover", "SWITCH_INTERVAL"]

#: The GIL switch interval (s) while the deciding pass and tracking threads overlap.
SWITCH_INTERVAL = 2e-4


class _Held:
    """A process-wide setting held while any of the contexts it hands out is open: ``apply()``
    on the first (returning what to restore), ``restore(saved)`` when the last one closes."""

    def __init__(self, apply: Callable[[], object], restore: Callable[[object], None]) -> None:
        self.apply, self.restore = apply, restore
        self.lock = threading.Lock()
        self.depth = 0
        self.saved: object = None

    @contextmanager
    def hold(self) -> Iterator[None]:
        with self.lock:
            if self.depth == 0:
                self.saved = self.apply()
            self.depth += 1
        try:
            yield
        finally:
            with self.lock:
                self.depth -= 1
                if self.depth == 0:
                    self.restore(self.saved)


def _collector_off() -> bool:
    was = gc.isenabled()
    gc.disable()
    return was


def _collector_back(was: object) -> None:
    if was:
        gc.enable()


def _interval_short() -> float:
    was = sys.getswitchinterval()
    sys.setswitchinterval(min(was, SWITCH_INTERVAL))
    return was


# process-wide by nature: what they hold is the interpreter's
_COLLECTION = _Held(_collector_off, _collector_back)
_HANDOVER = _Held(_interval_short, lambda was: sys.setswitchinterval(float(was)))  # type: ignore[arg-type]


def no_collection() -> AbstractContextManager[None]:
    """A context in which the cyclic garbage collector does not run (reference counting does)."""
    return _COLLECTION.hold()


def quick_handover() -> AbstractContextManager[None]:
    """A context in which a thread waiting for the GIL gets it within :data:`SWITCH_INTERVAL` s."""
    return _HANDOVER.hold()
