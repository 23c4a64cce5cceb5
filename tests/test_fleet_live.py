"""A fleet run live (issue 24's seam): the coordinator online (``FleetCoordinator.advance``) and one
``MissionExecutor`` per robot tracking the reference it decides (``CoordinatedLookout``), stepped in
time order as a live loop would — fed each robot's measurements of a ``simulate_fleet`` run, the
executors command exactly what that run did, under every policy, swaps and hand-offs included."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_fleet_reorder import _crossing

from mecanum.executor import FleetExecutor
from mecanum.fleet.schema import load_fleet
from mecanum.fleet.tracking import simulate_fleet


def _live(fleet, res):
    """Feed the fleet executor each robot's measurements of ``res``, in time order; per robot, its steps."""
    fx = FleetExecutor(fleet, seed=res.scenario.seed, policy=res.policy)
    runs = dict(zip(res.names, res.runs))
    steps: dict[str, list] = {name: [] for name in res.names}
    k = dict.fromkeys(res.names, 0)
    while True:
        left = [(float(run.time[k[n]]), n) for n, run in runs.items() if k[n] < run.time.size]
        if not left:
            break
        t = min(tt for tt, _ in left)
        for tt, name in sorted(left):
            if tt > t + 1e-9:
                continue
            steps[name].append(fx.step(name, runs[name].measurement[k[name]]))
            k[name] += 1
    return fx, steps


@pytest.mark.parametrize("name, policy", [("fleet-handoff", "shared"), ("fleet-handoff", "none"),
                                          ("crossing", "reorder"), ("crossing", "independent")])
def test_fed_a_fleet_runs_measurements_the_live_fleet_commands_what_the_run_did(name, policy):
    fleet = _crossing(12.0) if name == "crossing" else load_fleet(name)
    res = simulate_fleet(fleet, policy=policy, record="all")
    fx, steps = _live(fleet, res)
    for run, robot in zip(res.runs, res.names):
        got = np.array([s.wheel_speeds for s in steps[robot]])
        np.testing.assert_allclose(got, run.wheel_speeds, rtol=0, atol=1e-9, err_msg=robot)
        assert [s.time for s in steps[robot]] == pytest.approx(run.time.tolist(), abs=1e-9)
    dec = fx.coordinator.decisions()
    assert dec.waits == res.waits and dec.swaps == res.swaps
    if policy == "reorder":
        assert res.swaps  # the swap was decided live too


def test_a_blockage_reported_live_stops_the_robot_and_holds_the_one_behind_it():
    # A reports an obstacle of its own sensors from 5 s to 17 s (not in its scenario): its reference
    # stops, the coordinator holds B at the zone behind A (independent), as if it had been scripted
    from mecanum.fleet.scenario import FleetScenario

    scripted = _crossing(12.0)
    quiet = FleetScenario("crossing", tuple(type(r)(r.name, r.scenario.with_changes(obstacles=()))
                                            for r in scripted.robots), policy="independent")
    ref = simulate_fleet(scripted, policy="independent", record="all")
    fx = FleetExecutor(quiet)
    runs = dict(zip(ref.names, ref.runs))
    k = dict.fromkeys(ref.names, 0)
    out = {n: [] for n in ref.names}
    while any(k[n] < runs[n].time.size for n in runs):
        t = min(float(runs[n].time[k[n]]) for n in runs if k[n] < runs[n].time.size)
        for n in ref.names:
            if k[n] < runs[n].time.size and float(runs[n].time[k[n]]) <= t + 1e-9:
                blocked = ("camera",) if n == "A" and 5.0 - 1e-9 <= t < 17.0 - 1e-9 else ()
                out[n].append(fx.step(n, runs[n].measurement[k[n]], blocked=blocked))
                k[n] += 1
    for n, run in runs.items():
        np.testing.assert_allclose([s.wheel_speeds for s in out[n]], run.wheel_speeds, rtol=0, atol=1e-9, err_msg=n)
    assert any("camera" in s.blocked for s in out["A"])
    (w,) = fx.coordinator.decisions().waits
    assert w.robot == "B" and w.waits_for == ("A",) and math.isfinite(w.until)


def test_the_fleet_executor_names_an_unknown_robot():
    fx = FleetExecutor(load_fleet("fleet-handoff"))
    with pytest.raises(ValueError, match="no robot named"):
        fx.step("Z", (0.0, 0.0, 0.0))
    assert fx.due() and not fx.done
