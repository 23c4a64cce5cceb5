"""Write the built-in fleet scenarios ``fab-fleet``, ``fab-fleet-delays``, ``fleet-50`` and ``fab-fleet-200``
(deterministic).

    python bench/make_fleets.py            # rewrites src/mecanum/scenarios/{fab-fleet,fab-fleet-delays,fleet-50,fab-fleet-200}.toml
    python bench/make_fleets.py --check    # exits 1 when the files differ from what it would write

``fab-fleet``: routes along the lanes of a fab bay, written below by hand; each mission's duration is
its t_min × 1.4 + 1 s (rounded up to 0.5 s). Robots are added one at a time, each with the earliest
start time (a whole second) at which the nominal schedules stay consistent (``graph.violations()``
empty: no two robots nominally in one zone at once, every hand-off nominally kept).

``fleet-50``: 25 robots shuttle along rows y = 4 (i + 1) m and 25 along columns x = 4 (j + 1) m of a
104 m × 104 m hall, eight legs of 100 m each (≈ 600 s at Ts = 0.01 s); every row crosses every
column: 625 zones, ordered by the nominal schedules (which do not keep them: the gated schedule makes
robots wait). No hand-offs, so the graph is acyclic by construction.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from pathlib import Path

from mecanum.fleet import Handoff
from mecanum.fleet.scenario import FleetRobot, FleetScenario, fleet_problems, plan_fleet
from mecanum.fleet.schema import dump_fleet
from mecanum.model.missions import GlobalMission, Mission
from mecanum.model.profiles import MotionLimits, plan_t_min
from mecanum.model.sensors import Blockage, RandomBlockages
from mecanum.scenario.schema import parse_scenario

OUT = Path(__file__).resolve().parent.parent / "src" / "mecanum" / "scenarios"

FAB_TABLES = {
    "robot": {"wheel_radius": 0.076, "lx": 0.28, "ly": 0.32, "a_max": 0.5, "d_max": 0.6, "v_max": 1.2},
    "controller": {"sample_time": 0.01, "poles": [-2.5, -2.5, -5.0]},
    "noise": {"covariance": [[0.0009, 0.0, 0.0], [0.0, 0.0009, 0.0], [0.0, 0.0, 0.0003]]},
    "sonar": {"range": 3.0, "field_of_view_deg": 70.0, "safety_distance": 0.6},
}
PAPER_TABLES = {
    "robot": {"wheel_radius": 0.1, "lx": 0.25, "ly": 0.30, "a_max": 0.5, "d_max": 0.5, "v_max": 1.8},
    "controller": {"sample_time": 0.01, "poles": [-2.5, -2.5, -20.0]},
    "noise": {"covariance": [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.001]]},
}

# The fab bay: an east lane y = +1.2 m and a west lane y = -1.2 m from the stocker (x = 0) to
# x = 36 m; tool ports 3.3 m off the lanes, north (y = +4.5) and south (y = -4.5), at x = 8, 16, 24, 32.
N, S = 4.5, -4.5
E_LANE, W_LANE = 1.2, -1.2
TOOLS = {
    "stocker in": (0.0, N), "stocker out": (0.0, S),
    "litho": (8.0, N), "etch": (16.0, N), "depo": (24.0, N), "cmp": (32.0, N),
    "implant": (8.0, S), "diffusion": (16.0, S), "metrology": (24.0, S), "clean": (32.0, S),
}
# (robot, [(waypoint name, point)...], blockages (offset from its start (s), duration (s)), random rate (1/s)).
# Every robot starts and ends at a parking spot of its own (north wall y = 7, south wall y = -7, the
# bay's ends), so that it holds no shared zone at its start or end; ports, lanes and crossings are
# visited on the way.
def _port(name: str) -> tuple[str, tuple[float, float]]:
    return (name, TOOLS[name])


FAB_ROUTES: list[tuple[str, list[tuple[str, tuple[float, float]]], list[tuple[float, float]], float]] = [
    ("S1", [_port("stocker in"), ("east lane", (0.0, E_LANE)), ("litho aisle", (8.0, E_LANE)), ("litho port", TOOLS["litho"]),
            ("litho aisle", (8.0, E_LANE)), ("west lane", (8.0, W_LANE)), ("stocker aisle", (0.0, W_LANE)),
            _port("stocker out")], [(9.0, 3.0)], 0.0),
    ("L", [("litho park", (11.0, N)), ("litho port", TOOLS["litho"]), ("litho load", (8.0, N + 2.0))], [], 0.0),
    ("S2", [("stocker park", (-3.0, W_LANE)), ("stocker aisle", (0.0, W_LANE)), ("implant aisle", (8.0, W_LANE)),
            ("implant port", TOOLS["implant"]), ("implant aisle", (8.0, W_LANE)), ("stocker aisle", (0.0, W_LANE)),
            ("stocker park", (-3.0, W_LANE))], [], 0.0),
    ("I", [("implant park", (5.0, S)), ("implant port", TOOLS["implant"]), ("implant load", (8.0, S - 2.0))], [], 0.0),
    ("M1", [("park N14", (14.0, 7.0)), _port("etch"), ("etch aisle", (16.0, E_LANE)), ("depo aisle", (24.0, E_LANE)),
            _port("depo"), ("park N26", (26.0, 7.0))], [(6.0, 4.0)], 0.0),
    ("M2", [("park N34", (34.0, 7.0)), _port("cmp"), ("cmp aisle", (32.0, E_LANE)), ("clean aisle", (32.0, W_LANE)),
            _port("clean"), ("park S34", (34.0, -7.0))], [], 0.0),
    ("M3", [("park S6", (6.0, -7.0)), _port("implant"), ("implant aisle", (8.0, W_LANE)), ("metrology aisle", (24.0, W_LANE)),
            _port("metrology"), ("park S26", (26.0, -7.0))], [], 0.01),
    ("M4", [("park S22", (22.0, -7.0)), _port("metrology"), ("metrology aisle", (24.0, W_LANE)),
            ("diffusion aisle", (16.0, W_LANE)), _port("diffusion"), ("park S14", (14.0, -7.0))], [(4.0, 5.0)], 0.0),
    ("M5", [("park S18", (18.0, -7.0)), _port("diffusion"), ("diffusion aisle", (16.0, W_LANE)), ("etch aisle", (16.0, E_LANE)),
            _port("etch"), ("park N18", (18.0, 7.0))], [], 0.01),
    ("M6", [("park S30", (30.0, -7.0)), _port("clean"), ("clean aisle", (32.0, W_LANE)), ("east park", (39.0, W_LANE))], [], 0.0),
    ("M7", [("park N22", (22.0, 7.0)), _port("depo"), ("depo aisle", (24.0, E_LANE)), ("cmp aisle", (32.0, E_LANE)),
            _port("cmp"), ("park N30", (30.0, 7.0))], [], 0.0),
    ("M8", [("east park", (39.0, E_LANE)), ("cross aisle", (20.0, E_LANE)), ("inspection", (20.0, S))], [(12.0, 4.0)], 0.0),
]
#: Hand-offs (before robot, its mission, after robot, its mission): the shuttle leaves a pod at the
#: tool's port, the tool's loader takes it in.
FAB_HANDOFFS = [("S1", 3, "L", 1), ("S2", 3, "I", 1)]
FAB_ZONES = [(f"{name} port", TOOLS[name], 0.6) for name in ("litho", "etch", "depo", "cmp", "implant", "diffusion", "metrology", "clean")]


def _base(tables: dict) -> dict:
    return {"name": "robot", "missions": [{"start": [0.0, 0.0], "goal": [1.0, 0.0], "duration": 10.0}], **tables}


def _robot(name: str, tables: dict, points: list[tuple[str, tuple[float, float]]], factor: float, start_time: float,
           blockages: list[tuple[float, float]], rate: float, seed: int, mean: float = 4.0) -> FleetRobot:
    base = parse_scenario(_base(tables))
    limits: MotionLimits = base.limits
    missions = []
    for k in range(1, len(points)):
        a, b = points[k - 1][1], points[k][1]
        t = plan_t_min(math.dist(a, b), limits) * factor + 1.0
        missions.append(Mission(a, b, math.ceil(2.0 * t) / 2.0, None, f"to {points[k][0]}"))
    gm = GlobalMission(tuple(missions), 0.0, start_time)
    obstacles = tuple(Blockage(start_time + dt, d, f"{name} blocked {j + 1}") for j, (dt, d) in enumerate(blockages))
    random = RandomBlockages((rate,) * len(missions), "exponential", mean) if rate else None
    return FleetRobot(name, base.with_changes(name=name, global_mission=gm, obstacles=obstacles, random_obstacles=random,
                                              seed=seed))


def fab_fleet() -> FleetScenario:
    """All robots start at 0 s; while the nominal schedules break a dependency (two robots nominally
    in one zone at once, a hand-off not kept), the robot that must wait starts later by the deficit
    (rounded up to a whole second). Start times only grow; the result is deterministic."""
    from mecanum.fleet import DiscZone

    zones = tuple(DiscZone(n, c, r) for n, c, r in FAB_ZONES)
    handoffs = tuple(Handoff((b, i), (a, j)) for b, i, a, j in FAB_HANDOFFS)
    starts = [0.0] * len(FAB_ROUTES)

    def build(seed: int = 0) -> FleetScenario:
        robots = tuple(
            _robot(name, FAB_TABLES, points, 1.4, t0, blockages, rate, 0)
            for (name, points, blockages, rate), t0 in zip(FAB_ROUTES, starts)
        )
        return FleetScenario(
            "fab-fleet", robots, handoffs, zones, seed=seed,
            description=(
                "12 robots in a fab bay: two stocker shuttles hand pods to tool loaders (litho, implant), eight "
                "tool-to-tool movers on two shared lanes and their crossings, tool ports as user zones; scripted "
                "and random blockages"
            ),
        )

    index = {name: k for k, (name, *_) in enumerate(FAB_ROUTES)}
    for _ in range(5000):
        fleet = build()
        for h in handoffs:  # a mission that waits for a hand-off starts no earlier than its arrival
            arrival = fleet.robots[index[h.before[0]]].scenario.global_mission.nominal_ends[h.before[1] - 1]
            starts[index[h.after[0]]] = max(starts[index[h.after[0]]], float(math.ceil(arrival)))
        fleet = build()
        graph = plan_fleet(fleet).graph
        bad = graph.violations()
        if bad.size == 0:
            break
        e = int(bad[graph.nominal[graph.dst[bad]].argmin()])
        u, v = int(graph.src[e]), int(graph.dst[e])
        deficit = graph.nominal[u] + graph.lag[e] - graph.nominal[v]
        starts[int(graph.robot[v])] += float(math.ceil(deficit + 0.5))
    else:
        raise SystemExit("fab-fleet: the start times do not settle")
    problems = fleet_problems(fleet)
    if problems:
        raise SystemExit("fab-fleet: " + "; ".join(problems))
    return build(seed=7).with_changes(seed=7)


#: fab-fleet-delays: a bay's transport lanes crossed by tool-to-tool movers. Four shuttles run
#: east and back along lanes y = ±1.5, ±4.5 m (x from 0 to 40 m); six movers run north and back
#: across all four (x = 5 … 37.5 m, y from -8 to 8 m): 24 crossings, each visited by a shuttle and a
#: mover on each leg. Two movers' return legs wait for a shuttle's delivery (hand-offs).
BAY_SHUTTLES = [(f"T{k + 1}", y) for k, y in enumerate((-4.5, -1.5, 1.5, 4.5))]
BAY_MOVERS = [(f"M{k + 1}", x) for k, x in enumerate((5.0, 11.5, 18.0, 24.5, 31.0, 37.5))]
BAY_HANDOFFS = [("T1", 1, "M6", 2), ("T4", 1, "M5", 2)]
#: The delay-prone robots (a third of the bay's) and their blockages — the BTPG delay model (Su et
#: al., AAAI 2024: delay-prone agents stall now and then) as Poisson blockages: one per 20 s of
#: mission on average, lasting 6 s on average (exponential).
DELAY_PRONE = ("T1", "M2", "M4")
DELAY_RATE, DELAY_MEAN = 0.05, 6.0


def fab_fleet_delays() -> FleetScenario:
    """The crossing bay (:data:`BAY_SHUTTLES`, :data:`BAY_MOVERS`) packed in time: each robot starts
    at the earliest half second at which every dependency's *effective* slack (at the dependent
    robot's decision point, ``fleet.scenario.effective_slack``) is ≥ 0 and every hand-off is kept, so
    that with no delay no robot waits; missions at t_min × 1.25 + 1 s; the delay-prone robots
    (:data:`DELAY_PRONE`) blocked at random, the others never."""
    from mecanum.fleet.scenario import effective_slack

    routes = [(name, [("west end", (0.0, y)), ("east end", (40.0, y)), ("west end", (0.0, y))]) for name, y in BAY_SHUTTLES]
    routes += [(name, [("south port", (x, -8.0)), ("north port", (x, 8.0)), ("south port", (x, -8.0))])
               for name, x in BAY_MOVERS]
    handoffs = tuple(Handoff((b, i), (a, j)) for b, i, a, j in BAY_HANDOFFS)
    starts = [0.0] * len(routes)

    def build(seed: int = 0, count: int | None = None) -> FleetScenario:
        robots = tuple(
            _robot(name, FAB_TABLES, points, 1.25, t0, [], DELAY_RATE if name in DELAY_PRONE else 0.0, 0, DELAY_MEAN)
            for (name, points), t0 in list(zip(routes, starts))[:count]
        )
        names = {r.name for r in robots}
        handoffs_in = tuple(h for h in handoffs if h.before[0] in names and h.after[0] in names)
        return FleetScenario(
            "fab-fleet-delays", robots, handoffs_in, seed=seed, policy="reorder",
            description=(
                "A bay where coordination matters: 4 shuttles on the transport lanes crossed by 6 tool-to-tool movers "
                "(24 crossings, each passed on every leg), packed in time, 2 hand-offs; a third of the robots "
                "delay-prone (random blockages, one per 20 s lasting 6 s on average)"
            ),
        )

    def broken(fleet: FleetScenario, new: int) -> float | None:
        """None if every dependency holds at the decision points; else how much later robot ``new``
        should start (s): its own deficit where it waits, half a second where it makes another wait."""
        fp = plan_fleet(fleet)
        graph = fp.graph
        _, shift = effective_slack(fleet, fp)
        late = graph.nominal[graph.dst] + 1e-9 < graph.nominal[graph.src] + graph.lag
        bad = np.flatnonzero((shift > 0) | late)
        if bad.size == 0:
            return None
        mine = bad[graph.robot[graph.dst[bad]] == new]
        if mine.size:
            e = mine
            deficit = np.maximum(shift[e], graph.nominal[graph.src[e]] + graph.lag[e] - graph.nominal[graph.dst[e]])
            return max(0.5, math.ceil(2.0 * float(deficit.max())) / 2.0)
        return 0.5

    # robots added one at a time, each at the earliest start (a multiple of 0.5 s) that keeps every
    # dependency among those added so far: earlier robots never move, so the search ends
    for k in range(len(routes)):
        while True:
            more = broken(build(count=k + 1), k)
            if more is None:
                break
            starts[k] += more
    fleet = build()
    problems = fleet_problems(fleet)
    if problems:
        raise SystemExit("fab-fleet-delays: " + "; ".join(problems))
    return build(seed=7).with_changes(seed=7)


#: fab-fleet-200: a fab hall of HALL_COLUMNS × HALL_ROWS bays, each the crossing bay of
#: fab-fleet-delays (4 lane shuttles, 6 tool movers, 24 lane crossings, 2 hand-offs) run for ≈ 600 s:
#: shuttles go back and forth along their lane SHUTTLE_LEGS times, movers between their tool ports
#: MOVER_LEGS times. Bays are BAY_PITCH apart (far more than a zone: robots of two bays never meet).
#: A fifth of the robots are delay-prone.
HALL_COLUMNS, HALL_ROWS = 5, 4
BAY_PITCH = (50.0, 24.0)
SHUTTLE_LEGS, MOVER_LEGS = 13, 29
HALL_DELAY_PRONE = ("T1", "M3")
HALL_RATE, HALL_MEAN = 0.01, 4.0
MOVER_STAGGER = 3.0
#: Per bay: the shuttle's first leg delivers to the end of the lane, the mover takes over on its
#: third leg (the first that nominally starts after the delivery).
HALL_HANDOFFS = [("T1", 1, "M6", 3), ("T4", 1, "M5", 3)]


def fab_fleet_200() -> FleetScenario:
    """The bay's routes for ≈ 600 s, shuttles starting at 0 s and movers staggered by
    :data:`MOVER_STAGGER` s each (a bay's traffic is never idle: the zones' nominal orders do not
    keep the schedules, robots wait at the crossings as in fleet-50), repeated over the hall, robots
    renamed ``B<row><column>-<robot>``; refused if the fleet rules find a problem (a cycle of the
    hand-offs and the zones' orders, robots starting too close)."""

    def legs(a: tuple[float, float], b: tuple[float, float], n: int, names: tuple[str, str]) -> list:
        return [(names[j % 2], (a, b)[j % 2]) for j in range(n + 1)]

    bay = [(name, legs((0.0, y), (40.0, y), SHUTTLE_LEGS, ("west end", "east end")), 0.0) for name, y in BAY_SHUTTLES]
    bay += [(name, legs((x, -8.0), (x, 8.0), MOVER_LEGS, ("south port", "north port")), MOVER_STAGGER * (k + 1))
            for k, (name, x) in enumerate(BAY_MOVERS)]
    robots: list[FleetRobot] = []
    handoffs: list[Handoff] = []
    for row in range(HALL_ROWS):
        for col in range(HALL_COLUMNS):
            prefix = f"B{row + 1}{col + 1}-"
            dx, dy = col * BAY_PITCH[0], row * BAY_PITCH[1]
            for name, points, t0 in bay:
                moved = [(label, (p[0] + dx, p[1] + dy)) for label, p in points]
                robots.append(_robot(prefix + name, FAB_TABLES, moved, 1.25, t0, [],
                                     HALL_RATE if name in HALL_DELAY_PRONE else 0.0, 0, HALL_MEAN))
            handoffs += [Handoff((prefix + b, i), (prefix + a, j)) for b, i, a, j in HALL_HANDOFFS]
    fleet = FleetScenario(
        "fab-fleet-200", tuple(robots), tuple(handoffs), seed=7, policy="reorder",
        description=(
            f"A fab hall of {HALL_ROWS * HALL_COLUMNS} bays, 200 robots for ≈ 600 s: in each bay 4 shuttles go back and "
            "forth along the transport lanes and 6 movers between their tool ports across all four lanes (24 "
            "crossings per bay, passed on every leg), 2 hand-offs per bay; a fifth of the robots delay-prone "
            "(random blockages, one per 100 s lasting 4 s on average)"
        ),
    )
    problems = fleet_problems(fleet)
    if problems:
        raise SystemExit("fab-fleet-200: " + "; ".join(problems[:5]))
    return fleet


def fleet_50() -> FleetScenario:
    robots = []
    for k in range(50):
        c = 4.0 * (k // 2 + 1)
        ends = [(0.0, c), (104.0, c)] if k % 2 == 0 else [(c, 0.0), (c, 104.0)]
        points = [(f"end {j % 2}", ends[j % 2]) for j in range(9)]
        factor = 1.2 + 0.02 * ((7 * k) % 11)  # 1.2 … 1.4: robots out of step
        robots.append(_robot(f"R{k:02d}", PAPER_TABLES, points, factor, 0.0, [], 0.0, 0))
    fleet = FleetScenario(
        "fleet-50", tuple(robots),
        description="Stress case: 50 robots, 25 along rows and 25 along columns of a 104 m hall, 8 legs of 100 m each "
                    "(≈ 600 s at Ts = 0.01 s); every row crosses every column (625 zones)",
    )
    return fleet.with_changes(seed=0)


HEADERS = {
    "fab-fleet": "# Written by bench/make_fleets.py (routes, hand-offs and zones there; start times found so that the\n"
                 "# nominal schedules are consistent). Units: SI (m, s), angles in radians.\n",
    "fab-fleet-delays": "# Written by bench/make_fleets.py (a bay's lanes crossed by movers, packed in time, a third of\n"
                        "# the robots delay-prone). Units: SI (m, s), angles in radians.\n",
    "fleet-50": "# Written by bench/make_fleets.py: the fleet stress case. Units: SI (m, s), angles in radians.\n",
    "fab-fleet-200": "# Written by bench/make_fleets.py (one crossing bay packed in time, repeated over a hall of 20\n"
                     "# bays; a fifth of the robots delay-prone). Units: SI (m, s), angles in radians.\n",
}


def main(argv: list[str]) -> int:
    check = "--check" in argv
    status = 0
    for name, make in (("fab-fleet", fab_fleet), ("fab-fleet-delays", fab_fleet_delays), ("fleet-50", fleet_50),
                       ("fab-fleet-200", fab_fleet_200)):
        text = HEADERS[name] + dump_fleet(make())
        path = OUT / f"{name}.toml"
        if check:
            if not path.exists() or path.read_text(encoding="utf-8") != text:
                sys.stderr.write(f"{path}: differs from what bench/make_fleets.py writes\n")
                status = 1
        else:
            path.write_text(text, encoding="utf-8")
    return status


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
