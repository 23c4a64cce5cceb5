"""Kinematics: identities of eq. (4), exact SE(2) integration against an ODE solver."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from oracles import se2_exp, se2_log
from scipy.integrate import solve_ivp

from mecanum.model.kinematics import (
    B,
    B_pinv,
    MecanumGeometry,
    body_jacobian,
    body_jacobian_pinv,
    body_twist,
    inverse_kinematics,
    max_abs_wheel_speed,
    se2_exp_step,
    wheel_limit_scale,
    world_twist,
    wrap_angle,
)

GEOM = MecanumGeometry(wheel_radius=0.1, lx=0.25, ly=0.30)
angles = st.floats(-50.0, 50.0, allow_nan=False)
speeds = st.floats(-5.0, 5.0, allow_nan=False)
twists = st.tuples(speeds, speeds, st.floats(-3.0, 3.0, allow_nan=False))
geoms = st.builds(
    MecanumGeometry,
    wheel_radius=st.floats(0.02, 0.5),
    lx=st.floats(0.05, 1.0),
    ly=st.floats(0.05, 1.0),
)


def test_eq4_matches_paper_entries():
    """B(θ) equals the paper's eq. (4) written out entry by entry."""
    th = 0.7
    c, s, r, l = math.cos(th), math.sin(th), GEOM.wheel_radius, GEOM.l
    paper = (r / 4) * np.array(
        [
            [c + s, c - s, c - s, c + s],
            [s - c, s + c, s + c, s - c],
            [-1 / l, 1 / l, -1 / l, 1 / l],
        ]
    )
    np.testing.assert_allclose(B(GEOM, th), paper, atol=1e-15)


@given(theta=angles, geom=geoms)
def test_B_times_pinv_is_identity_and_matches_numpy(theta, geom):
    b, bp = B(geom, theta), B_pinv(geom, theta)
    np.testing.assert_allclose(b @ bp, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(bp, np.linalg.pinv(b), rtol=1e-9, atol=1e-9)


def test_body_jacobian_pinv_is_the_pseudo_inverse():
    np.testing.assert_allclose(body_jacobian_pinv(GEOM), np.linalg.pinv(body_jacobian(GEOM)), atol=1e-12)


@given(theta=angles, twist=twists, geom=geoms)
def test_forward_after_inverse_is_identity(theta, twist, geom):
    u = inverse_kinematics(geom, theta, twist)
    np.testing.assert_allclose(world_twist(geom, theta, u), twist, atol=1e-10)


def test_pure_motions_have_the_expected_wheel_patterns():
    r = GEOM.wheel_radius
    np.testing.assert_allclose(body_twist(GEOM, [1, 1, 1, 1]), [r, 0, 0], atol=1e-15)
    np.testing.assert_allclose(body_twist(GEOM, [-1, 1, 1, -1]), [0, r, 0], atol=1e-15)
    np.testing.assert_allclose(body_twist(GEOM, [-1, 1, -1, 1]), [0, 0, r / GEOM.l], atol=1e-15)


def test_vectorized_over_batch_dimensions():
    rng = np.random.default_rng(3)
    th = rng.uniform(-3, 3, size=(4, 5))
    tw = rng.normal(size=(4, 5, 3))
    u = inverse_kinematics(GEOM, th, tw)
    assert u.shape == (4, 5, 4)
    for i in range(4):
        for j in range(5):
            np.testing.assert_allclose(u[i, j], B_pinv(GEOM, th[i, j]) @ tw[i, j], atol=1e-12)


def _ode_pose(pose, twist, dt):
    def rhs(_t, x):
        c, s = math.cos(x[2]), math.sin(x[2])
        return [c * twist[0] - s * twist[1], s * twist[0] + c * twist[1], twist[2]]

    sol = solve_ivp(rhs, (0.0, dt), pose, method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1]


@pytest.mark.parametrize("seed", range(40))
def test_exact_step_matches_ode_solution(seed):
    rng = np.random.default_rng(seed)
    pose = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3)])
    wheels = rng.uniform(-20, 20, size=4)
    if seed % 4 == 0:  # include pure translations (ω = 0) and tiny rotations
        wheels = np.array([1.0, -1.0, -1.0, 1.0]) * rng.uniform(-20, 20) + rng.uniform(-1e-7, 1e-7)
    dt = rng.choice([0.01, 0.1, 1.0, 3.0])
    twist = body_twist(GEOM, wheels)
    exact = se2_exp_step(pose, twist, dt)
    ode = _ode_pose(pose, twist, dt)
    np.testing.assert_allclose(exact[:2], ode[:2], atol=1e-9)
    assert abs(wrap_angle(exact[2] - ode[2])) < 1e-9


@given(pose=st.tuples(speeds, speeds, st.floats(-3.1, 3.1)), twist=twists, dt=st.floats(1e-3, 1.0))
def test_log_inverts_exp(pose, twist, dt):
    if abs(twist[2] * dt) >= math.pi:  # the log returns the shorter rotation
        return
    target = se2_exp_step(pose, twist, dt)
    np.testing.assert_allclose(se2_log(pose, target, dt), twist, atol=1e-8)
    np.testing.assert_allclose(se2_exp(pose, twist, dt)[:2], target[:2], atol=1e-9)  # the compiled step = the numpy oracle


@given(twist=twists, wmax=st.floats(0.5, 50.0))
def test_wheel_limit_scales_the_whole_twist(twist, wmax):
    geom = MecanumGeometry(0.1, 0.25, 0.3, max_wheel_speed=wmax)
    k = wheel_limit_scale(geom, twist)
    assert 0 < k <= 1
    u = inverse_kinematics(geom, 0.0, np.asarray(twist) * k)
    assert np.max(np.abs(u)) <= wmax * (1 + 1e-12)
    if k < 1:  # saturated: the limit is reached exactly
        assert np.max(np.abs(u)) == pytest.approx(wmax, rel=1e-12)
    np.testing.assert_allclose(
        max_abs_wheel_speed(geom, twist), np.max(np.abs(inverse_kinematics(geom, 0.0, twist))), rtol=1e-12, atol=1e-12
    )


@given(a=st.floats(-1e3, 1e3))
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


@pytest.mark.parametrize("field", ["wheel_radius", "lx", "ly", "max_wheel_speed"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_geometry_rejects_bad_values(field, bad):
    kwargs = dict(wheel_radius=0.1, lx=0.25, ly=0.3, max_wheel_speed=10.0)
    kwargs[field] = bad
    with pytest.raises(ValueError, match=field):
        MecanumGeometry(**kwargs)
