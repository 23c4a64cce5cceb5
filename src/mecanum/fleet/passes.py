"""Cyclic garbage collection held off while a fleet pass runs (one owner of the rule).

A fleet pass (``plan_fleet``, the deciding pass, ``simulate_fleet``) allocates a few hundred thousand
long-lived containers — graph events, visit orders, each re-planned reference's knots — and
CPython's full collections, triggered by that growth, traverse the whole heap each time: on
``fab-fleet-200`` a third of ``plan_fleet`` and a quarter of the deciding pass (docs/benchmarks.md).
The passes build no reference cycles of their own (their objects are freed by reference counting),
so nothing is lost by collecting after them instead of during them.

:func:`no_collection` is re-entrant and thread-safe: collection is off while any pass of any thread
runs, and back to what it was (on, unless the caller had turned it off) when the last one ends.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager

__all__ = ["no_collection"]


class _Pauses:
    """The passes running now (a count, under a lock) and whether collection was on before the first."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.depth = 0
        self.was_enabled = False

    @contextmanager
    def hold(self) -> Iterator[None]:
        with self.lock:
            if self.depth == 0:
                self.was_enabled = gc.isenabled()
                gc.disable()
            self.depth += 1
        try:
            yield
        finally:
            with self.lock:
                self.depth -= 1
                if self.depth == 0 and self.was_enabled:
                    gc.enable()


_PAUSES = _Pauses()  # process-wide by nature: the collector it holds off is the interpreter's


def no_collection() -> AbstractContextManager[None]:
    """A context in which the cyclic garbage collector does not run (reference counting does)."""
    return _PAUSES.hold()
