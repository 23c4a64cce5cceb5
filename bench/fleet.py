"""Benchmark of the fleet engine (issue 12): fleet-50 over 600 s, re-planning after delay messages,
Monte Carlo of fab-fleet under each policy.

``python bench/fleet.py [--repeats N] [--runs R] [--skip-montecarlo]`` prints, as median wall times:

1. ``plan_fleet`` of ``fleet-50`` (zones from the paths, the graph) — once per scenario;
2. ``simulate_fleet`` of ``fleet-50`` (3 M robot-steps at Ts = 0.01 s): the deciding pass, the
   tracking pass with 1 and 2 threads, against the peer: the same 50 robots simulated alone, one
   after the other (``simulate`` per robot: what the robots cost without a fleet) — target ≤ 1 s;
3. the cost of acting on delay messages: ``fleet-50`` with its first robot jammed 20 s at 30 s,
   under ``shared``: the wall time of acting on each delivered message that made robots re-plan
   (every robot it reached re-planned, their own messages sent) — target ≤ 10 ms per event;
4. ``reorder`` on ``fleet-50``: the whole run (target ≤ 1 s) against ``shared``, one re-ordering
   check (whether a swap pays and, when it does, the incremental acyclicity check; target ≤ 1 ms),
   ``ZoneOrders.swap`` alone on random swaps;
5. ``R`` Monte Carlo runs of ``fab-fleet-delays`` (where coordination matters) and of ``fab-fleet``
   under each policy: wall time, on-time probability, mean and p95 summed lateness, global
   lateness, time held at dependencies, collisions, unfinished runs (targets: ``reorder``'s mean
   summed lateness ≥ 20 % below ``shared``'s, ``shared``'s below ``independent``'s).

Propagating one delay through a 1,000-node graph (target ≤ 1 ms) is measured by bench/fleet_graph.py.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from floor import median_time  # noqa: E402 - the benchmarks' one timing helper

from mecanum.fleet.coordinator import FleetCoordinator, decide_fleet
from mecanum.fleet.reorder import ZoneOrders
from mecanum.fleet.scenario import plan_fleet
from mecanum.fleet.schema import load_fleet
from mecanum.fleet.tracking import _track, simulate_fleet, simulate_fleet_batch
from mecanum.model.sensors import Blockage
from mecanum.sim.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--skip-montecarlo", action="store_true")
    args = ap.parse_args()

    fleet = load_fleet("fleet-50")
    simulate_fleet(load_fleet("fleet-handoff"))  # compile / load the kernels first
    t_plan = median_time(lambda: plan_fleet(fleet), args.repeats)
    fp = plan_fleet(fleet)
    steps = 0
    dec = decide_fleet(fleet, fleet.seed, "independent", fp)
    runs = _track(fleet, dec, 1)
    steps = sum(len(r.time) for r in runs)
    t_dec = median_time(lambda: decide_fleet(fleet, fleet.seed, "independent", fp), args.repeats)
    t_tr1 = median_time(lambda: _track(fleet, dec, 1), args.repeats)
    t_tr2 = median_time(lambda: _track(fleet, dec, 2), args.repeats)
    t_all2 = median_time(lambda: simulate_fleet(fleet, policy="independent", fplan=fp, workers=2), args.repeats)
    alone = [r.scenario for r in fleet.robots]
    t_solo = median_time(lambda: [simulate(sc) for sc in alone], max(1, args.repeats // 2))

    co = FleetCoordinator(fleet, fleet.seed, "independent", fp)
    co.run()
    per_event = t_dec / max(co.handled, 1)
    t_sh = median_time(lambda: decide_fleet(fleet, fleet.seed, "shared", fp), args.repeats)
    shared = decide_fleet(fleet, fleet.seed, "shared", fp)
    delivered = sum(1 for m in shared.messages if np.isfinite(m.delivered))
    # a jam: the first row robot blocked 20 s at 30 s; every robot its delay reaches re-plans
    jam_robots = list(fleet.robots)
    jam_robots[0] = replace(jam_robots[0], scenario=jam_robots[0].scenario.with_changes(
        obstacles=(Blockage(30.0, 20.0, "jam"),)))
    jam = replace(fleet, robots=tuple(jam_robots))
    jam_fp = plan_fleet(jam)
    cost = [decide_fleet(jam, jam.seed, "shared", jam_fp).deliveries for _ in range(args.repeats)]
    acting = [c for c in cost[-1] if c[2] > 0]
    worst = [max(w for _, w, k in c if k > 0) for c in cost if any(k > 0 for _, _, k in c)]

    rows = [
        ("fleet-50: plan_fleet (625 zones)", f"{t_plan:.3f} s", "once per scenario", ""),
        (f"fleet-50: deciding pass ({len(dec.waits)} waits)", f"{t_dec:.3f} s", "", ""),
        (f"  per coordinator decision ({co.handled} events acted on)", f"{per_event * 1e6:.1f} µs", "<= 50 µs",
         "the whole pass / events (set-up and the end's bookkeeping included)"),
        ("fleet-50: tracking pass, 1 thread", f"{t_tr1:.3f} s", "", f"{t_tr1 / steps * 1e9:.0f} ns/robot-step"),
        ("fleet-50: tracking pass, 2 threads", f"{t_tr2:.3f} s", "", f"x{t_tr1 / t_tr2:.2f} vs 1 thread"),
        (f"fleet-50: simulate_fleet, 2 threads ({steps / 1e6:.2f} M robot-steps)", f"{t_all2:.3f} s", "<= 1 s",
         f"x{t_all2 / t_solo:.2f} the 50 robots alone ({t_solo:.3f} s)"),
        (f"fleet-50 shared: {len(shared.messages)} messages, {delivered} delivered", f"{t_sh:.3f} s", "",
         f"+{(t_sh - t_dec) * 1e3:.1f} ms vs independent"),
        (f"fleet-50 + a 20 s jam, shared: {len(cost[-1])} messages acted on, {len(acting)} with re-plans",
         f"{statistics.median([w for _, w, k in acting]) * 1e3:.2f} ms" if acting else "-", "<= 10 ms",
         f"per message with re-plans (median); worst {statistics.median(worst) * 1e3:.2f} ms, "
         f"{max((k for _, _, k in acting), default=0)} robots at most" if worst else ""),
        ("  every delivery of that run, in all", f"{statistics.median([sum(w for _, w, _ in c) for c in cost]) * 1e3:.1f} ms",
         "", f"{len(cost[-1])} deliveries, {statistics.median([sum(w for _, w, _ in c) for c in cost]) / max(len(cost[-1]), 1) * 1e6:.0f} µs each"),
    ]

    # reorder on fleet-50: the whole run, and the cost of one re-ordering check (whether a swap
    # pays, the incremental acyclicity check when it does), measured on the jam run
    t_re = median_time(lambda: simulate_fleet(fleet, policy="reorder", fplan=fp, workers=2), args.repeats)
    t_sh2 = median_time(lambda: simulate_fleet(fleet, policy="shared", fplan=fp, workers=2), args.repeats)
    checks: list[float] = []
    swaps_made: list[float] = []

    class Timed(FleetCoordinator):
        def swap_gain(self, *a, **k):  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            out = super().swap_gain(*a, **k)
            checks.append(time.perf_counter() - t0)
            return out

    jam_co = Timed(jam, jam.seed, "reorder", jam_fp)
    jam_dec = jam_co.run()
    orders = ZoneOrders(fp.graph)
    rng = np.random.default_rng(0)
    enters = [e for seq in orders.seq.values() for e, _ in seq[1:]]
    for e in rng.choice(enters, size=min(400, len(enters)), replace=False).tolist():
        t0 = time.perf_counter()
        orders.swap(int(e))
        swaps_made.append(time.perf_counter() - t0)
    rows += [
        ("fleet-50: simulate_fleet, reorder, 2 threads", f"{t_re:.3f} s", "<= 1 s", f"x{t_re / t_sh2:.2f} shared ({t_sh2:.3f} s)"),
        (f"fleet-50 + jam, reorder: {len(checks)} re-ordering checks, {len(jam_dec.swaps)} swaps",
         f"{statistics.median(checks) * 1e6:.1f} µs" if checks else "-", "<= 1 ms",
         f"per check (median); max {max(checks) * 1e3:.2f} ms" if checks else ""),
        (f"fleet-50: ZoneOrders.swap, {len(swaps_made)} random swaps ({orders.swaps} kept acyclic)",
         f"{statistics.median(swaps_made) * 1e6:.1f} µs", "<= 1 ms",
         f"incremental acyclicity (Pearce–Kelly); max {max(swaps_made) * 1e3:.2f} ms, {orders.searched} events searched"),
    ]

    if not args.skip_montecarlo:
        # what each policy buys where coordination matters: fab-fleet-delays
        bay = load_fleet("fab-fleet-delays")
        seeds = list(range(args.runs))
        summed: dict[str, float] = {}
        for policy in ("none", "independent", "shared", "reorder"):
            t = time.perf_counter()
            b = simulate_fleet_batch(bay, seeds, policy=policy)
            dt = time.perf_counter() - t
            late = np.maximum(b.robot_lateness, 0.0).sum(axis=1)
            summed[policy] = float(late.mean())
            ratio = f", x{summed[policy] / summed['shared']:.3f} shared" if policy == "reorder" else ""
            rows.append((f"fab-fleet-delays: {args.runs} runs, {policy}", f"{dt:.1f} s",
                         f"on time {100 * b.on_time().mean():.1f} %",
                         f"summed lateness mean {late.mean():.2f} s{ratio}, p95 {np.percentile(late, 95):.2f} s; "
                         f"global {np.maximum(b.lateness, 0.0).mean():.2f} s; held {b.zone_wait.sum(axis=1).mean():.1f} s/run; "
                         f"collisions {int(b.collision.sum())}, unfinished {int((~b.completed).sum())}"))
        fab = load_fleet("fab-fleet")
        seeds = list(range(args.runs))
        for policy in ("none", "independent", "shared", "reorder"):
            t = time.perf_counter()
            b = simulate_fleet_batch(fab, seeds, policy=policy)
            dt = time.perf_counter() - t
            rows.append((f"fab-fleet: {args.runs} runs, {policy}", f"{dt:.1f} s",
                         f"on time {100 * b.on_time().mean():.1f} %",
                         f"lateness mean {b.lateness.mean():.2f} s, held {b.zone_wait.sum(axis=1).mean():.1f} s/run, "
                         f"collisions {int(b.collision.sum())}, failures {len(b.failures)}"))

    width = [max(len(r[i]) for r in rows) for i in range(4)]
    head = ("benchmark", "median", "target", "comparison")
    print(" | ".join(h.ljust(w) for h, w in zip(head, width)))
    print("-|-".join("-" * w for w in width))
    for r in rows:
        print(" | ".join(c.ljust(w) for c, w in zip(r, width)))


if __name__ == "__main__":
    main()
