"""Fleets generated the way a user's tooling writes them, for the safety tests (documents, not objects).

Each generator returns a fleet *document* (the dict a TOML file parses to), so the fleets go through
the file boundary that ``mecanum validate`` checks, and can be written for the command line:

- :func:`grid`: ``rows`` robots shuttle along the rows y = c (i + 1) and ``cols`` along the columns
  x = c (j + 1) of a hall, back and forth (every leg crosses every robot of the other kind: the same
  crossing is visited once per leg); a spacing c a little over r_a + r_b + margin puts the zones of
  one route within a braking distance of each other;
- :func:`walk`: robots leave a parking spot of their own, wander over a lattice of crossings
  (straight legs along its lines; zones revisited, passed twice in a row, met in any order) and
  come back to park.

Durations are each leg's t_min times a factor (missions that cannot be on time are allowed too),
start times may be large (1e4 s), robots may have scripted blockages, and the fleet any policy,
message latency and loss, horizon.
"""

from __future__ import annotations

import math
import random
from typing import Any

from mecanum.model.profiles import MotionLimits, plan_t_min

ROBOT = {"wheel_radius": 0.1, "lx": 0.25, "ly": 0.30, "a_max": 0.5, "d_max": 0.5, "v_max": 1.8}
LIMITS = MotionLimits(ROBOT["a_max"], ROBOT["d_max"], ROBOT["v_max"])
#: Low measurement noise: the tracking error stays well inside the zone margin (the tests check the
#: coordination, not the controller).
NOISE = {"covariance": [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-5]]}
POLICIES = ("none", "independent", "shared", "reorder")


def _robot(name: str, points: list[tuple[float, float]], factor: float, start_time: float,
           rnd: random.Random, blockages: int) -> dict[str, Any]:
    missions: list[dict[str, Any]] = []
    for k in range(1, len(points)):
        a, b = points[k - 1], points[k]
        t = plan_t_min(math.dist(a, b), LIMITS) * factor
        m: dict[str, Any] = {"goal": [float(b[0]), float(b[1])], "duration": round(max(t, 0.5), 2)}
        if k == 1:
            m = {"start": [float(a[0]), float(a[1])], **m}
        missions.append(m)
    doc: dict[str, Any] = {"name": name, "start_time": float(start_time), "missions": missions}
    span = sum(m["duration"] for m in missions)
    if blockages:  # within the robot's nominal run
        doc["obstacles"] = [{"kind": "blockage", "start": round(start_time + rnd.uniform(0.0, span), 2),
                             "duration": round(rnd.uniform(0.5, 8.0), 2)} for _ in range(blockages)]
    return doc


def fleet_document(robots: list[dict[str, Any]], *, policy: str = "shared", margin: float = 0.2,
                   latency: float = 0.0, loss: float = 0.0, horizon: float | None = None,
                   jerk: float | None = None, name: str = "generated") -> dict[str, Any]:
    """The fleet document of ``robots`` (as :func:`grid` and :func:`walk` make them); ``jerk``
    (m/s³): jerk-limited profiles for every robot."""
    doc: dict[str, Any] = {
        "name": name, "seed": 0, "robot": dict(ROBOT), "noise": dict(NOISE),
        "fleet": {"policy": policy, "margin": margin, "message_latency": latency, "message_loss": loss},
        "robots": robots,
    }
    if horizon is not None:
        doc["horizon"] = float(horizon)
    if jerk is not None:
        doc["profile"] = "jerk-limited"
        doc["robot"]["j_max"] = float(jerk)
    return doc


def grid(rows: int, cols: int, *, legs: int = 2, spacing: float = 3.0, seed: int = 0, factors: tuple[float, float] = (1.1, 1.6),
         start_spread: float = 20.0, start_base: float = 0.0, blockages: int = 0, **fleet: Any) -> dict[str, Any]:
    """A grid of crossing shuttles (see the module notes); ``seed`` draws the factors, start times
    (``start_base`` + [0, ``start_spread``] s) and ``blockages`` scripted blockages per robot."""
    rnd = random.Random(seed)
    width, height = spacing * (cols + 1), spacing * (rows + 1)
    lines = [((0.0, spacing * (i + 1)), (width, spacing * (i + 1))) for i in range(rows)]
    lines += [((spacing * (j + 1), 0.0), (spacing * (j + 1), height)) for j in range(cols)]
    robots = []
    for k, (a, b) in enumerate(lines):
        points = [a if m % 2 == 0 else b for m in range(legs + 1)]
        robots.append(_robot(f"{'r' if k < rows else 'c'}{k if k < rows else k - rows}", points, rnd.uniform(*factors),
                             start_base + round(rnd.uniform(0.0, start_spread), 2), rnd, blockages))
    return fleet_document(robots, **fleet)


def walk(robots: int, *, legs: int = 5, size: int = 3, lattice: float = 3.0, seed: int = 0,
         factors: tuple[float, float] = (1.1, 1.8), start_spread: float = 20.0, start_base: float = 0.0,
         blockages: int = 0, **fleet: Any) -> dict[str, Any]:
    """Robots wandering over a ``size`` × ``size`` lattice of crossings ``lattice`` m apart (see the
    module notes): robot k parks 4 m off its west (k even) or east side, on row k // 2 (mod size + 1)."""
    rnd = random.Random(seed)
    out = []
    edge = lattice * size
    for k in range(robots):
        y = lattice * ((k // 2) % (size + 1))
        west = k % 2 == 0
        park, entry = ((-4.0 - 2.0 * (k // (2 * size + 2)), y), (0.0, y)) if west else \
            ((edge + 4.0 + 2.0 * (k // (2 * size + 2)), y), (edge, y))
        points = [park, entry]
        cur = entry
        for _ in range(legs):
            while True:
                q = (cur[0], lattice * rnd.randint(0, size)) if rnd.random() < 0.5 else (lattice * rnd.randint(0, size), cur[1])
                if q != cur:
                    break
            points.append(q)
            cur = q
        if cur[0] != entry[0] and cur[1] != entry[1]:
            points.append((cur[0], entry[1]))
        if points[-1] != entry:
            points.append(entry)
        points.append(park)
        out.append(_robot(f"w{k}", points, rnd.uniform(*factors), start_base + round(rnd.uniform(0.0, start_spread), 2),
                          rnd, blockages))
    return fleet_document(out, **fleet)

