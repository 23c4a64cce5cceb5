"""Independent numpy implementations of the compiled equations, for the tests only (oracles).

The package computes the control law, the SE(2) step and logarithm and the EKF once, compiled, in
``mecanum.kernel.loop``; these are the same equations written again from docs/DESIGN in plain numpy, so
the tests can hold the compiled code to them.
"""

from __future__ import annotations

import math

import numpy as np

from mecanum.model.estimation import EstimatorParams, process_noise
from mecanum.model.kinematics import (
    MecanumGeometry,
    body_jacobian,
    body_jacobian_pinv,
    wheel_limit_scale,
    world_to_body,
    wrap_angle,
)


def se2_exp(pose, twist, dt):
    """Pose after holding a body twist for dt (closed form, numpy)."""
    p = np.asarray(pose, dtype=float)
    xi = np.asarray(twist, dtype=float)
    phi = xi[..., 2] * dt
    small = np.abs(phi) < 1e-4
    safe = np.where(small, 1.0, phi)
    a = np.where(small, 1.0 - phi * phi / 6.0, np.sin(safe) / safe)
    b = np.where(small, phi / 2.0 - phi**3 / 24.0, (1.0 - np.cos(safe)) / safe)
    dxb = (a * xi[..., 0] - b * xi[..., 1]) * dt
    dyb = (b * xi[..., 0] + a * xi[..., 1]) * dt
    th = p[..., 2]
    out = np.empty(np.broadcast_shapes(p.shape, xi.shape))
    out[..., 0] = p[..., 0] + np.cos(th) * dxb - np.sin(th) * dyb
    out[..., 1] = p[..., 1] + np.sin(th) * dxb + np.cos(th) * dyb
    out[..., 2] = wrap_angle(th + phi)
    return out


def se2_log(pose, target, dt):
    """Constant body twist that takes pose to target in dt (the inverse of se2_exp)."""
    p = np.asarray(pose, dtype=float)
    q = np.asarray(target, dtype=float)
    th = p[..., 2]
    c, s = np.cos(th), np.sin(th)
    dx, dy = q[..., 0] - p[..., 0], q[..., 1] - p[..., 1]
    dxb, dyb = c * dx + s * dy, -s * dx + c * dy
    phi = np.asarray(wrap_angle(q[..., 2] - th), dtype=float)
    half = phi / 2.0
    small = np.abs(phi) < 1e-4
    safe = np.where(small, 1.0, half)
    a = np.where(small, 1.0 - phi * phi / 12.0, safe * np.cos(safe) / np.where(small, 1.0, np.sin(safe)))
    out = np.empty(np.broadcast_shapes(p.shape, q.shape))
    out[..., 0] = (a * dxb + half * dyb) / dt
    out[..., 1] = (-half * dxb + a * dyb) / dt
    out[..., 2] = phi / dt
    return out


def velocity_command(gains, ts, measured, ref_now, ref_next):
    """v = K (Y_ref − Y) + (Y_ref(t+Ts) − Y_ref(t)) / Ts, angle differences wrapped."""
    y, r0, r1 = (np.asarray(a, dtype=float) for a in (measured, ref_now, ref_next))
    err = r0 - y
    err[..., 2] = wrap_angle(err[..., 2])
    ff = r1 - r0
    ff[..., 2] = wrap_angle(ff[..., 2])
    return np.asarray(gains, dtype=float) * err + ff / ts


def command(geometry: MecanumGeometry, poles, ts, discretization, measured, ref_now, ref_next):
    """(wheel speeds (..., 4), v (..., 3), saturation (...)) of the paper's controller, in numpy."""
    y = np.asarray(measured, dtype=float)
    v = velocity_command(-np.asarray(poles, dtype=float), ts, y, ref_now, ref_next)
    twist = se2_log(y, y + v * ts, ts) if discretization == "exact" else world_to_body(y[..., 2], v)
    scale = wheel_limit_scale(geometry, twist)
    return (twist * scale[..., None]) @ body_jacobian_pinv(geometry).T, v, scale


def ekf_predict(xh, P, wheel_speeds, geometry: MecanumGeometry, ts: float, params: EstimatorParams):
    """Propagate (estimate (x, y, θ, κ), covariance) over one sample holding the wheel speeds."""
    xi = body_jacobian(geometry) @ np.asarray(wheel_speeds, dtype=float)
    kappa = xh[3]
    pose = se2_exp(xh[:3], kappa * xi, ts)
    d = pose[:2] - xh[:2]
    c, s = math.cos(xh[2]), math.sin(xh[2])
    F = np.eye(4)
    F[0, 2], F[1, 2] = -d[1], d[0]
    F[0, 3] = (c * xi[0] - s * xi[1]) * ts
    F[1, 3] = (s * xi[0] + c * xi[1]) * ts
    F[2, 3] = xi[2] * ts
    q_xy, q_t, walk2 = process_noise(params, geometry, ts)
    return np.append(pose, kappa), F @ P @ F.T + np.diag([q_xy, q_xy, q_t, walk2])


def ekf_update(xh, P, measured, covariance):
    """Correct (estimate, covariance) with one measured pose of covariance W (H = [I₃ 0])."""
    y = np.asarray(measured, dtype=float)
    nu = y - xh[:3]
    nu[2] = wrap_angle(nu[2])
    S = P[:3, :3] + np.asarray(covariance, dtype=float) + 1e-15 * np.eye(3)
    K = P[:, :3] @ np.linalg.inv(S)
    out = xh + K @ nu
    out[2] = wrap_angle(out[2])
    Pn = P - K @ P[:3, :]
    return out, 0.5 * (Pn + Pn.T)


def noise(covariance, rng: np.random.Generator, n: int):
    """n measurement-noise samples e = L z (L Lᵀ = W) from rng's standard normals, shape (n, 3)."""
    w = np.asarray(covariance, dtype=float)
    try:
        f = np.linalg.cholesky(w)
    except np.linalg.LinAlgError:
        lam, q = np.linalg.eigh(w)
        f = q * np.sqrt(np.clip(lam, 0.0, None))
    z = rng.standard_normal((n, 3))
    return z[:, 0:1] * f[:, 0] + z[:, 1:2] * f[:, 1] + z[:, 2:3] * f[:, 2]


def _arrays(profile):
    t, p, v = (np.array(x, dtype=float) for x in (profile._kt, profile._kp, profile._kv))
    a = np.append(np.asarray(profile.accelerations, dtype=float), 0.0)
    j = np.append(np.asarray(profile.jerks if profile.jerks is not None else [0.0] * len(profile.durations)), 0.0)
    return t, p, v, a, j


def sample(profile, times):
    """Position, velocity, acceleration of a PiecewiseProfile at times (numpy, searchsorted)."""
    t, p, v, a, j = _arrays(profile)
    tt = np.asarray(times, dtype=float)
    k = np.searchsorted(t, tt, side="right") - 1
    before = k < 0
    k = np.clip(k, 0, t.size - 1)
    dt = tt - t[k]
    acc0 = np.where(before, 0.0, a[k])
    jk = np.where(before, 0.0, j[k])
    pos = p[k] + v[k] * dt + 0.5 * acc0 * dt * dt + jk * dt**3 / 6.0
    return pos, v[k] + acc0 * dt + 0.5 * jk * dt * dt, acc0 + jk * dt


def invert(profile, q, side):
    """First (side="left") or last ("right") time a non-decreasing profile is at q (numpy)."""
    t, p, v, a, j = _arrays(profile)
    q = np.asarray(q, dtype=float)
    if p.size == 1:
        return np.full(q.shape, t[0])
    qc = np.clip(q, p[0], p[-1])
    k = np.clip(np.searchsorted(p, qc, side=side) - 1, 0, p.size - 2)
    dq = qc - p[k]
    vk, ak, jk, length = v[k], a[k], j[k], t[k + 1] - t[k]
    root = np.sqrt(np.maximum(vk * vk + 2.0 * ak * dq, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(vk + root > 0, 2.0 * dq / np.where(vk + root > 0, vk + root, 1.0), 0.0)
    lo, hi = np.zeros(q.shape), np.broadcast_to(length, q.shape).copy()
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        below = vk * mid + 0.5 * ak * mid * mid + jk * mid**3 / 6.0 < dq
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    tau = np.where(jk != 0.0, hi if side == "left" else lo, tau)
    if side == "right":
        tau = np.where((vk == 0.0) & (ak == 0.0) & (jk == 0.0), length, tau)
    return t[k] + np.minimum(tau, length)


def earliest_rendezvous(t0, s0, v0, nominal, t_lo, t_hi, limits, tol=1e-12):
    """The earliest trapezoid rendezvous with ``nominal`` in [t_lo, t_hi] (s), by plain bisection
    on its definition: at t the robot, leaving (s0, v0) at t0, can be exactly in the nominal's state
    (position, speed capped to [0, v_max]) when min_time ≤ t − t0 ≤ max_time to it (to rounding),
    which holds from the earliest such t on. None when it does not hold at t_hi."""
    from mecanum.kernel.trapezoid import max_time_raw as _max_time_raw
    from mecanum.kernel.trapezoid import min_time_raw as _min_time_raw

    a, d, vmax = limits.a_max, limits.d_max, limits.v_max

    def feasible(t):
        p, w = nominal.state(t)
        w = min(max(w, 0.0), vmax)
        tau = t - t0
        tmin = _min_time_raw(s0, v0, p, w, a, d, vmax)
        slack = 1e-14 * max(abs(t0), tau, tmin)
        return tmin < math.inf and tmin - slack <= tau <= _max_time_raw(s0, v0, p, w, a, d) + slack

    lo = max(t_lo, t0)
    if t_hi < lo or not feasible(t_hi):
        return None
    if feasible(lo):
        return lo
    hi = t_hi
    while hi - lo > tol and lo < 0.5 * (lo + hi) < hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    return hi


def rendezvous_gap(t0, s0, v0, nominal, t, limits):
    """τ − min_time (s) of the rendezvous at t: 0 at the earliest one, unless the robot can ride
    along the nominal over an interval (then it is 0 to rounding all along it)."""
    from mecanum.kernel.trapezoid import min_time_raw as _min_time_raw

    p, w = nominal.state(t)
    w = min(max(w, 0.0), limits.v_max)
    return (t - t0) - _min_time_raw(s0, v0, p, w, limits.a_max, limits.d_max, limits.v_max)
