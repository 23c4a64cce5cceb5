"""The interpreter settings a fleet pass holds (``mecanum.fleet.passes``): held while any pass of
any thread runs, nested or overlapping in any order, and back to what they were after the last one
— also when the caller had the collector off, or a pass raised."""

from __future__ import annotations

import gc
import random
import sys
import threading

import pytest

from mecanum.fleet.passes import SWITCH_INTERVAL, no_collection, quick_handover


@pytest.fixture
def settings_restored():  # type: ignore[no-untyped-def]
    was_gc, was_interval = gc.isenabled(), sys.getswitchinterval()
    yield
    (gc.enable if was_gc else gc.disable)()
    sys.setswitchinterval(was_interval)


def test_nested_holds_and_a_raising_pass_restore_the_settings(settings_restored):
    gc.enable()
    sys.setswitchinterval(0.005)
    with pytest.raises(RuntimeError):
        with no_collection(), quick_handover():
            assert not gc.isenabled() and sys.getswitchinterval() == pytest.approx(SWITCH_INTERVAL)
            with no_collection(), quick_handover():
                assert not gc.isenabled()
            assert not gc.isenabled() and sys.getswitchinterval() == pytest.approx(SWITCH_INTERVAL)
            raise RuntimeError("a pass failed")
    assert gc.isenabled() and sys.getswitchinterval() == pytest.approx(0.005)
    gc.disable()  # the caller's own choice stays
    with no_collection():
        pass
    assert not gc.isenabled()


def test_overlapping_passes_in_threads_leave_the_settings_as_they_were(settings_restored):
    gc.enable()
    sys.setswitchinterval(0.004)
    seen: list[bool] = []
    start = threading.Barrier(6)

    def passes(seed: int) -> None:
        rnd = random.Random(seed)
        start.wait()
        for _ in range(200):
            with no_collection(), quick_handover():
                seen.append(gc.isenabled())
                if rnd.random() < 0.3:
                    threading.Event().wait(rnd.random() * 1e-4)

    threads = [threading.Thread(target=passes, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not any(seen)  # never on inside a pass
    assert gc.isenabled() and sys.getswitchinterval() == pytest.approx(0.004)
