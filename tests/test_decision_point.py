"""The gate's decision point (:func:`mecanum.fleet.scenario.decision_sample`) against its definition
scanned sample by sample: the last sample from ``lo`` on from which braking with the robot's limits
still stops before the gate — on references made of rest-to-rest missions, with gates anywhere,
at a mission's goal exactly (the reference comes to rest at the gate and leaves it again: where the
closed form's guess may land far past the answer), and a rounding either side of it."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum.fleet.scenario import AT_GATE, _crossing, decision_sample, stop_point
from mecanum.model.profiles import MotionLimits, PiecewiseProfile, rest_to_rest, t_min


def scanned(p: PiecewiseProfile, limits: MotionLimits, t0: float, ts: float, s_g: float, lo: int) -> int | None:
    """The definition, one sample at a time (no budget: the references here are short)."""
    tol = AT_GATE * max(1.0, abs(s_g))
    if p.p_end < s_g - tol or (p.rests_at_end and p.p_end <= s_g + tol):
        return None
    k = lo
    if stop_point(p, limits, t0 + ts * k) > s_g + tol:
        return lo
    while stop_point(p, limits, t0 + ts * (k + 1)) <= s_g + tol:
        k += 1
    return k


@st.composite
def references(draw):  # type: ignore[no-untyped-def]
    lim = MotionLimits(a_max=draw(st.floats(0.2, 1.5)), d_max=draw(st.floats(0.2, 1.5)), v_max=draw(st.floats(0.3, 1.5)))
    t, s, pieces, goals = draw(st.floats(-20.0, 20.0)), 0.0, [], []
    for _ in range(draw(st.integers(1, 4))):
        dist = draw(st.floats(0.5, 12.0))
        slack = draw(st.sampled_from([0.0, draw(st.floats(0.0, 8.0))]))
        p = rest_to_rest(dist, lim, t_min(dist, lim) + slack, t0=t, p0=s)
        pieces.append(p)
        t, s = p.t_end, p.p_end
        goals.append(s)
        if draw(st.booleans()):  # a rest at the goal before the next mission
            rest = draw(st.floats(0.05, 5.0))
            pieces.append(PiecewiseProfile(t, s, 0.0, (rest,), (0.0,)))
            t += rest
    return lim, PiecewiseProfile.join(pieces), goals


@settings(max_examples=150, deadline=None)
@given(ref=references(), ts=st.sampled_from([0.01, 0.02, 0.05]), where=st.data())
def test_decision_sample_is_the_last_sample_that_still_stops_before_the_gate(ref, ts, where):
    lim, p, goals = ref
    t0 = p.t0 - where.draw(st.floats(0.0, 1.0))
    n = int(math.ceil((p.t_end - t0) / ts))
    s_g = where.draw(st.one_of(
        st.sampled_from(goals),  # at a goal: at rest exactly at the gate
        st.sampled_from(goals).map(lambda g: g * (1 + 3e-16) + 1e-13),  # a rounding past it
        st.floats(0.1, goals[-1])))  # anywhere
    lo = where.draw(st.integers(0, max(n - 1, 0)))
    got = decision_sample(p, lim, t0, ts, s_g, lo, 10**7)
    assert got == scanned(p, lim, t0, ts, s_g, lo)


def test_the_closed_form_guess_stays_in_the_braking_phase_that_reaches_the_gate():
    """A fab-fleet-200 shuttle (found by profiling the deciding pass): cruising at 0.844 m/s, braking at d = 0.6
    m/s² exactly to rest at the gate s = 32 m at t = 56 s, leaving at once. In the braking phase
    the stop point is 32 m to rounding (A = 0, B = 1.1e-16, C = -3.6e-15): the crossing solved
    as -C/B was 32 s past the phase, and the decision point was searched back one sample at a
    time from there (3,000 evaluations, each time the robot's next gate was scheduled)."""
    lim = MotionLimits(a_max=0.5, d_max=0.6, v_max=1.2)
    q = PiecewiseProfile(37.18845381810872, 16.712719073971478, 0.8442269090543598,
                         (54.592955151576064 - 37.18845381810872, 56.0 - 54.592955151576064, 1.68845381810872),
                         (0.0, -0.6, 0.5))
    guess = _crossing(q, 32.0, lim.d_max, 49.2)
    assert guess is not None and 49.2 <= guess <= 56.0 + 1e-9
    assert decision_sample(q, lim, 15.0, 0.01, 32.0, 3420, 10**7) == scanned(q, lim, 15.0, 0.01, 32.0, 3420) == 4100
