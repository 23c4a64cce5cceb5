"""Conflict zones from paths: exact intervals against a dense sampling oracle, invariances, analytic cases."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mecanum.fleet import (
    DiscZone,
    LinearTiming,
    PolygonZone,
    Route,
    ZoneError,
    conflict_zones,
    segment_intervals,
    start_conflicts,
)

SETTINGS = settings(max_examples=40, deadline=None)
coord = st.floats(-10.0, 10.0)
point = st.tuples(coord, coord)


def point_segment_distance(p, a, b):
    """Distance from points p (n, 2) to the segment a–b, by clamped projection (the oracle's geometry)."""
    ab = b - a
    w = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.hypot(*(p - (a + w[:, None] * ab)).T)


def sampled_interval(a0, a1, b0, b1, r, n=20001):
    """Arc lengths along a0–a1 of the samples strictly within r of segment b0–b1; (lo, hi, step)."""
    la = np.hypot(*(a1 - a0))
    u = np.linspace(0.0, la, n)
    inside = point_segment_distance(a0 + np.outer(u / la, a1 - a0), b0, b1) < r
    if not inside.any():
        return None, None, la / (n - 1)
    k = np.flatnonzero(inside)
    assert np.all(np.diff(k) == 1), "the set within r of a segment is convex: one run of samples"
    return u[k[0]], u[k[-1]], la / (n - 1)


def route(name, pts, speed=1.0, start=0.0):
    pts = np.asarray(pts, dtype=float)
    length = np.hypot(*np.diff(pts, axis=0).T).sum()
    return Route(name, pts, LinearTiming.at_speed(length, speed, start))


def segments_apart(a0, a1, b0, b1):
    return np.hypot(*(np.subtract(a1, a0))) > 1e-3 and np.hypot(*(np.subtract(b1, b0))) > 1e-3


@SETTINGS
@given(point, point, point, point, st.floats(0.05, 5.0))
def test_segment_intervals_agree_with_dense_sampling(a0, a1, b0, b1, r):
    if not segments_apart(a0, a1, b0, b1):
        return
    a0, a1, b0, b1 = map(np.array, (a0, a1, b0, b1))
    got = segment_intervals(a0, a1, b0, b1, r)
    for (lo, hi), (p0, p1, q0, q1) in (((got[0], got[1]), (a0, a1, b0, b1)), ((got[2], got[3]), (b0, b1, a0, a1))):
        s_lo, s_hi, h = sampled_interval(p0, p1, q0, q1, r)
        if s_lo is None:
            assert hi - lo <= 2 * h  # nothing sampled: at most a sliver between samples
        else:
            assert lo <= s_lo + 1e-9 and s_lo - h <= lo + 1e-9
            assert s_hi <= hi + 1e-9 and hi <= s_hi + h + 1e-9


@SETTINGS
@given(point, point, point, point, st.floats(0.05, 5.0))
def test_segment_intervals_are_symmetric(a0, a1, b0, b1, r):
    if not segments_apart(a0, a1, b0, b1):
        return
    ab = segment_intervals(a0, a1, b0, b1, r)
    ba = segment_intervals(b0, b1, a0, a1, r)
    np.testing.assert_allclose(ab, (ba[2], ba[3], ba[0], ba[1]), atol=1e-9)


def test_segment_intervals_vectorise_over_pairs():
    rng = np.random.default_rng(3)
    a0, a1, b0, b1 = (rng.uniform(-5, 5, (7, 3, 2)) for _ in range(4))
    r = rng.uniform(0.1, 2.0, (7, 3))
    batch = segment_intervals(a0, a1, b0, b1, r)
    for i in range(7):
        for j in range(3):
            one = segment_intervals(a0[i, j], a1[i, j], b0[i, j], b1[i, j], r[i, j])
            for got, want in zip(batch, one):
                assert got[i, j] == want or (got[i, j] > 1e300 and want > 1e300)


@st.composite
def fleets(draw, n_max=4, k_max=5):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(2, n_max))
    routes = []
    for k in range(n):
        pts = rng.uniform(-10, 10, (rng.integers(2, k_max + 1), 2))
        routes.append(route(f"R{k}", pts, speed=rng.uniform(0.5, 2.0), start=rng.uniform(0, 20)))
    radii = rng.uniform(0.1, 0.8, n)
    margin = float(rng.uniform(0.0, 0.5))
    return routes, radii, margin


def held(zones, robot):
    """The progress intervals (m) a robot holds some zone, sorted."""
    return sorted((v.s_enter, v.s_exit) for z in zones for v in z.visits if v.robot == robot)


@SETTINGS
@given(fleets())
def test_zones_cover_exactly_where_footprints_come_too_close(case):
    """Whole pipeline, broad phase included, against sampling: a sample of a robot's route is in one
    of its zones if and only if it is within r_a + r_b + margin of another robot's path."""
    routes, radii, margin = case
    zones = conflict_zones(routes, radii, margin)
    for a, ra in enumerate(routes):
        s = np.linspace(0, ra.length, 4001)
        h = s[1]
        seg = np.clip(np.searchsorted(ra.breaks, s, side="right") - 1, 0, ra.points.shape[0] - 2)
        w = (s - ra.breaks[seg]) / np.diff(ra.breaks)[seg]
        p = ra.points[seg] + w[:, None] * (ra.points[seg + 1] - ra.points[seg])
        close = np.zeros(s.size, dtype=bool)
        for b, rb in enumerate(routes):
            if b == a:
                continue
            d = np.min([point_segment_distance(p, rb.points[k], rb.points[k + 1]) for k in range(rb.points.shape[0] - 1)],
                       axis=0)
            close |= d < radii[a] + radii[b] + margin
        spans = held(zones, a)
        inside = np.zeros(s.size, dtype=bool)
        for lo, hi in spans:
            inside |= (s >= lo - 1e-9) & (s <= hi + 1e-9)
        # every close sample is held; a held sample is close or within one sample of a close one
        # (zones are the hull of their pieces on a route: an uncovered gap inside one zone is allowed
        # only where another robot's piece bridges it — not in a two-robot fleet)
        assert not np.any(close & ~inside)
        if len(routes) == 2:
            near = close | np.roll(close, 1) | np.roll(close, -1)
            assert not np.any(inside & ~near)
        for (lo1, hi1), (lo2, _) in zip(spans[:-1], spans[1:]):
            assert lo2 > hi1 + 1e-9  # distinct zones of one robot are apart


@SETTINGS
@given(fleets())
def test_zones_are_symmetric_in_the_robots(case):
    routes, radii, margin = case
    zones = conflict_zones(routes, radii, margin)
    rev = conflict_zones(routes[::-1], radii[::-1], margin)
    n = len(routes)

    def visits(zs, flip):
        return sorted(
            tuple(sorted((routes[(n - 1 - v.robot) if flip else v.robot].name, round(v.s_enter, 7), round(v.s_exit, 7))
                         for v in z.visits))
            for z in zs)

    assert visits(zones, False) == visits(rev, True)


@SETTINGS
@given(fleets(), st.floats(0, 2 * np.pi), st.tuples(st.floats(-100, 100), st.floats(-100, 100)))
def test_zones_are_invariant_under_rotation_and_translation(case, angle, shift):
    routes, radii, margin = case
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    moved = [Route(r.name, r.points @ rot.T + np.array(shift), r.timing) for r in routes]
    a = conflict_zones(routes, radii, margin)
    b = conflict_zones(moved, radii, margin)
    # robustly: compare each robot's held intervals (zones near tangency may appear or vanish)
    for k in range(len(routes)):
        ha, hb = held(a, k), held(b, k)
        assert len(ha) == len(hb) or _has_sliver(ha + hb)
        if len(ha) == len(hb):
            np.testing.assert_allclose(np.array(ha).reshape(-1, 2), np.array(hb).reshape(-1, 2), atol=1e-6)


def _has_sliver(spans):
    return any(hi - lo < 1e-6 for lo, hi in spans)


def test_parallel_routes_farther_apart_than_the_threshold_give_no_zone():
    a = route("A", [[0, 0], [10, 0], [20, 0]])
    for gap, expected in ((1.31, 0), (1.29, 1)):
        b = route("B", [[0, gap], [20, gap]], start=3.0)
        zones = conflict_zones([a, b], [0.5, 0.4], 0.4)  # threshold 1.3 m
        assert len(zones) == expected
    (z,) = conflict_zones([a, route("B", [[0, 1.0], [20, 1.0]])], [0.5, 0.4], 0.4)
    assert [(v.robot, v.s_enter, v.s_exit) for v in z.visits] == [(0, 0.0, 20.0), (1, 0.0, 20.0)]


@SETTINGS
@given(st.floats(0.15, np.pi - 0.15), st.floats(0.05, 1.0), st.floats(0.05, 1.0), st.floats(0.0, 1.0),
       st.floats(-3, 3), st.floats(-3, 3))
def test_a_crossing_gives_one_zone_with_the_analytic_interval(phi, ra, rb, margin, ca, cb):
    """A along x through the crossing at ca (m from its middle), B at angle φ through it at cb:
    on each route, the zone is the crossing ± (r_a + r_b + margin)/sin φ."""
    big = 20.0
    a = route("A", [[-big + ca, 0], [big + ca, 0]])
    d = np.array([np.cos(phi), np.sin(phi)])
    b = route("B", [(-big + cb) * d, (big + cb) * d], start=100.0)
    half = (ra + rb + margin) / np.sin(phi)
    # the crossing's formula holds while the zone's ends and their nearest points on the other
    # route lie inside both segments (else the zone is cut at a route's end, or measured to it)
    for c, other in ((ca, cb), (cb, ca)):  # ends ±half from the crossing, along each route
        for end in (-half, half):
            assume(abs(end - c) <= big and abs(end * np.cos(phi) - other) <= big)
    (z,) = conflict_zones([a, b], [ra, rb], margin)
    va, vb = sorted(z.visits, key=lambda v: v.robot)
    assert va.s_enter == pytest.approx(big - ca - half, abs=1e-9)
    assert va.s_exit == pytest.approx(big - ca + half, abs=1e-9)
    assert vb.s_enter == pytest.approx(big - cb - half, abs=1e-9)
    assert vb.s_exit == pytest.approx(big - cb + half, abs=1e-9)
    # nominal times from each route's timing: A at 1 m/s from 0 s, B from 100 s; A visits first
    assert [v.robot for v in z.visits] == [0, 1]
    assert z.visits[1].nominal_enter == pytest.approx(100.0 + vb.s_enter)


def test_three_routes_through_one_point_are_one_zone_ordered_by_entry_then_robot():
    routes = [
        route("A", [[-10, 0], [10, 0]], start=5.0),
        route("B", [[0, -10], [0, 10]], start=0.0),
        route("C", [[-7, -7], [7, 7]], start=5.0 + 10 - np.hypot(7, 7)),  # reaches the origin with A
    ]
    (z,) = conflict_zones(routes, 0.3, 0.1)
    assert len(z.visits) == 3 and z.robots[0] == 1
    enters = [v.nominal_enter for v in z.visits]
    assert enters == sorted(enters)
    tie = conflict_zones([route("A", [[-10, 0], [10, 0]]), route("B", [[0, -10], [0, 10]])], 0.3, 0.1)[0]
    assert tie.visits[0].nominal_enter == tie.visits[1].nominal_enter and tie.robots == (0, 1)


def test_two_separate_crossings_are_two_zones_numbered_by_time():
    a = route("A", [[0, 0], [20, 0], [20, 20]])
    b = route("B", [[10, -5], [10, 5], [30, 10]], start=2.0)  # crosses A's first leg, then its second
    zones = conflict_zones([a, b], 0.3, 0.1)
    assert [z.name for z in zones] == ["zone 0", "zone 1"]
    assert zones[0].visits[0].nominal_enter < zones[1].visits[0].nominal_enter
    assert all(len(z.visits) == 2 for z in zones)


def test_user_disc_and_polygon_zones_give_the_inflated_intervals():
    a = route("A", [[0, 0], [20, 0]])
    r, m = 0.4, 0.1
    disc = DiscZone("port", (6.0, 0.5), 1.0)
    square = PolygonZone("aisle", ((12, -1), (14, -1), (14, 1), (12, 1)))
    zones = {z.name: z for z in conflict_zones([a], r, m, [disc, square])}
    (vd,) = zones["port"].visits
    half = np.sqrt((1.0 + r + m) ** 2 - 0.5**2)
    assert (vd.s_enter, vd.s_exit) == pytest.approx((6.0 - half, 6.0 + half), abs=1e-12)
    (vs,) = zones["aisle"].visits
    assert (vs.s_enter, vs.s_exit) == pytest.approx((12 - r - m, 14 + r + m), abs=1e-12)
    # the rounded corner of the inflated square: a route passing beside it at y = 1 + 0.3
    b = route("B", [[0, 1.3], [20, 1.3]])
    (vb,) = conflict_zones([b], r, m, [square])[0].visits
    half = np.sqrt((r + m) ** 2 - 0.3**2)
    assert (vb.s_enter, vb.s_exit) == pytest.approx((12 - half, 14 + half), abs=1e-12)
    # a zone no route meets is dropped; a route beside the polygon beyond the inflation meets nothing
    assert conflict_zones([route("C", [[0, 1.51], [20, 1.51]])], r, m, [square]) == ()


def test_a_user_zone_overlapping_a_crossing_merges_with_it():
    routes = [route("A", [[-10, 0], [10, 0]]), route("B", [[0, -10], [0, 10]], start=30.0)]
    zones = conflict_zones(routes, 0.3, 0.1, [DiscZone("junction", (0.5, 0.0), 0.5)])
    assert len(zones) == 1 and zones[0].name == "junction" and zones[0].sources == ("junction",)
    va = zones[0].visits[0]
    assert va.s_enter == pytest.approx(10 - 0.7) and va.s_exit == pytest.approx(10.5 + 0.5 + 0.4)


@SETTINGS
@given(fleets(n_max=6), st.lists(point, min_size=0, max_size=3))
def test_polygon_zone_intervals_agree_with_sampling(case, _unused):
    routes, radii, margin = case
    square = PolygonZone("sq", ((-2, -3), (3, -1), (2, 2), (-3, 1)))
    zones = conflict_zones(routes, radii, margin, [square])
    poly = np.array(square.vertices, dtype=float)
    for a, ra in enumerate(routes):
        s = np.linspace(0, ra.length, 4001)
        seg = np.clip(np.searchsorted(ra.breaks, s, side="right") - 1, 0, ra.points.shape[0] - 2)
        w = (s - ra.breaks[seg]) / np.diff(ra.breaks)[seg]
        p = ra.points[seg] + w[:, None] * (ra.points[seg + 1] - ra.points[seg])
        edge = np.min([point_segment_distance(p, poly[k], poly[(k + 1) % 4]) for k in range(4)], axis=0)
        e = np.roll(poly, -1, axis=0) - poly
        cross = e[None, :, 0] * (p[:, None, 1] - poly[None, :, 1]) - e[None, :, 1] * (p[:, None, 0] - poly[None, :, 0])
        inside_poly = np.all(cross >= 0, axis=1)
        close = inside_poly | (edge < radii[a] + margin)
        held_all = held(zones, a)
        covered = np.zeros(s.size, dtype=bool)
        for lo, hi in held_all:
            covered |= (s >= lo - 1e-9) & (s <= hi + 1e-9)
        assert not np.any(close & ~covered)


def test_start_conflicts_name_the_pairs():
    a = route("A", [[0, 0], [5, 0]])
    b = route("B", [[0.9, 0], [5, 5]])
    c = route("C", [[10, 0], [5, -5]])
    assert start_conflicts([a, b, c], 0.5) == (("A", "B"),)
    assert start_conflicts([a, b, c], [0.4, 0.4, 0.4]) == ()
    assert start_conflicts([a, b, c], 0.4, margin=0.2) == (("A", "B"),)
    assert start_conflicts([a, b, c], 5.0) == (("A", "B"), ("B", "C"))  # A–C exactly 10 m: touching
    assert start_conflicts([a, b, c], 5.01) == (("A", "B"), ("A", "C"), ("B", "C"))


def test_linear_timing_first_and_last_times_with_rests():
    tm = LinearTiming(np.array([0.0, 10.0, 10.0, 20.0]), np.array([2.0, 12.0, 15.0, 25.0]))
    first, last = tm.time_at(np.array([-1.0, 0.0, 5.0, 10.0, 15.0, 20.0, 30.0]))
    np.testing.assert_array_equal(first, [2.0, 2.0, 7.0, 12.0, 20.0, 25.0, 25.0])
    np.testing.assert_array_equal(last, [2.0, 2.0, 7.0, 15.0, 20.0, np.inf, np.inf])


def test_route_from_a_nominal_plan_uses_its_path_profile_and_missions():
    from mecanum.model.missions import GlobalMission, Mission, plan
    from mecanum.model.profiles import MotionLimits

    gm = GlobalMission((Mission((0, 0), (40, 0), 35.0), Mission((40, 0), (40, 20), 30.0)))
    nominal = plan(gm, MotionLimits(0.5, 0.5, 1.8))
    r = Route.from_plan("A", nominal)
    np.testing.assert_array_equal(r.stops, [40.0, 60.0])
    first, last = r.timing.time_at(np.array([40.0]))
    assert first[0] == pytest.approx(nominal.missions[0].planned_end)
    other = route("B", [[30, -10], [30, 10]], start=0.0)  # crosses at x = 30 m, about 27 s into A's plan
    (z,) = conflict_zones([r, other], 0.5, 0.0)
    va = next(v for v in z.visits if v.robot == 0)
    assert (va.s_enter, va.s_exit) == pytest.approx((29.0, 31.0), abs=1e-12)
    assert va.nominal_enter == pytest.approx(float(nominal.progress.time_at(29.0)[0]))


@pytest.mark.parametrize(
    "make, message",
    [(lambda: Route("A", [[0, 0], [0, 0]], LinearTiming.at_speed(1, 1)), "A: consecutive points must differ"),
     (lambda: Route("A", [[0, 0]], LinearTiming.at_speed(1, 1)), r"A: points must have shape"),
     (lambda: Route("A", [[0, 0], [1, 0]], LinearTiming.at_speed(1, 1), [0.5]), "A: stops must"),
     (lambda: DiscZone("d", (0, 0), -1.0), "d: radius"),
     (lambda: PolygonZone("p", ((0, 0), (1, 0), (1, 1), (0.5, 0.2))), "p: vertices must form a strictly convex"),
     (lambda: conflict_zones([route("A", [[0, 0], [1, 0]])], -0.1), "radii"),
     (lambda: conflict_zones([route("A", [[0, 0], [1, 0]]), route("A", [[0, 1], [1, 1]])], 0.1), "names"),
     (lambda: conflict_zones([route("A", [[0, 0], [1, 0]])], 0.1, -1.0), "margin")],
)
def test_bad_inputs_are_named(make, message):
    with pytest.raises(ZoneError, match=message):
        make()


@SETTINGS
@given(st.integers(0, 2**32 - 1), st.integers(2, 300), st.floats(0.01, 30.0))
def test_the_broad_phase_finds_every_overlapping_pair_once(seed, n, size):
    from mecanum.fleet.zones import _candidate_pairs, _segment_candidates

    rng = np.random.default_rng(seed)
    lo = rng.uniform(-50, 50, (n, 2))
    hi = lo + rng.exponential(size, (n, 2)) * (rng.random((n, 1)) < 0.9)
    owner = rng.integers(0, 6, n)
    i, j = _candidate_pairs(lo, hi, owner)
    a, b = np.triu_indices(n, 1)
    ok = (owner[a] != owner[b]) & (lo[a, 0] <= hi[b, 0]) & (lo[b, 0] <= hi[a, 0]) \
        & (lo[a, 1] <= hi[b, 1]) & (lo[b, 1] <= hi[a, 1])
    sw = owner[a[ok]] > owner[b[ok]]
    want = set(zip(np.where(sw, b[ok], a[ok]).tolist(), np.where(sw, a[ok], b[ok]).tolist()))
    got = list(zip(i.tolist(), j.tolist()))
    assert len(got) == len(set(got)) and set(got) == want
    # segments cut into pieces for their boxes: every pair within the pad is still a candidate
    p0, p1 = lo, hi * np.where(rng.random((n, 1)) < 0.5, 1.0, -1.0)
    keep = np.hypot(*(p1 - p0).T) > 1e-9
    p0, p1, owner = p0[keep], p1[keep], owner[keep]
    pad = np.full(p0.shape[0], 0.3)
    si, sj = _segment_candidates(p0, p1, owner, pad)
    cand = set(zip(si.tolist(), sj.tolist()))
    a, b = np.triu_indices(p0.shape[0], 1)
    ua_lo, ua_hi, _, _ = segment_intervals(p0[a], p1[a], p0[b], p1[b], 0.6)
    close = (ua_hi > ua_lo) & (owner[a] != owner[b])
    for x, y in zip(a[close].tolist(), b[close].tolist()):
        assert (x, y) in cand or (y, x) in cand


def test_start_conflicts_on_a_grid_equal_all_pairs():
    # the start check by neighbouring cells (linear in robots: 15,000 starts took 5.5 GB as a matrix)
    # against the all-pairs matrix, on random starts, radii and margins
    from types import SimpleNamespace

    from mecanum.fleet.zones import start_conflicts

    rng = np.random.default_rng(0)
    for _ in range(40):
        n = int(rng.integers(2, 80))
        pts = rng.uniform(-5, 5, (n, 2)) * rng.choice([0.2, 1.0, 3.0])
        routes = [SimpleNamespace(name=f"R{i}", points=np.array([pts[i], pts[i] + 1.0])) for i in range(n)]
        rad, margin = rng.uniform(0.1, 0.8, n), float(rng.uniform(0.0, 0.5))
        d = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
        i, j = np.nonzero(np.triu(d < rad[:, None] + rad[None, :] + margin, k=1))
        assert start_conflicts(routes, rad, margin) == tuple((f"R{a}", f"R{b}") for a, b in zip(i, j))


def test_candidate_pairs_are_the_overlapping_boxes_of_different_robots():
    # the grid search (pairs only across owners within a cell: one robot's 10,000 segments in one
    # cell took 3.3 GB) against every pair of boxes
    from mecanum.fleet.zones import _candidate_pairs

    rng = np.random.default_rng(1)
    for _ in range(60):
        n = int(rng.integers(2, 120))
        lo = rng.uniform(0, 20, (n, 2)) * rng.choice([0.1, 1.0, 5.0])
        hi = lo + rng.exponential(1.0, (n, 2))
        owner = rng.integers(0, int(rng.integers(1, 6)), n).astype(np.intp)
        i, j = _candidate_pairs(lo, hi, owner)
        got = set(zip(i.tolist(), j.tolist()))
        assert len(got) == len(i)  # each pair once
        want = {(a, b) if owner[a] < owner[b] else (b, a)
                for a in range(n) for b in range(a + 1, n)
                if owner[a] != owner[b] and (lo[a] <= hi[b]).all() and (lo[b] <= hi[a]).all()}
        assert got == want
