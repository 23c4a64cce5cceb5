"""The compiled closed-loop kernel: controller + exact plant integration, sample after sample.

This is the inner loop of :mod:`mecanum.simulation`, compiled with numba: for each run and each
sample k it forms ``Y_k = X_k + e_k``, the paper's control law (feedback linearisation with the
zero-order-hold-exact feed-forward, see :mod:`mecanum.control`), the wheel speeds through J⁺ with the
wheel-speed limit, and moves the true state exactly over the sample (closed-form SE(2) exponential,
see :mod:`mecanum.kinematics`). The same compiled code serves a single run and a batch of runs, so a
batch reproduces single runs exactly. The vectorised numpy functions of :mod:`mecanum.control` and
:mod:`mecanum.kinematics` are the readable reference implementation; the tests hold the two equal.

Numba is used because the loop is sequential in time and tiny per step: numpy's per-call overhead
made it 40x (single run) to 5x (1,000 runs) slower than the targets in ``docs/benchmarks.md``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

__all__ = ["ACC_FIELDS", "control_law", "track_kernel"]

#: Columns of the per-run accumulator: Σ|e_i|, Σe_i², max|e_i| (i = x, y, θ; e = y_ref − X), then
#: Σ‖u‖² (rad²/s²), ‖u_last‖² and max|u_i| (rad/s), then the smallest saturation factor.
ACC_FIELDS = (
    "sum_abs_x", "sum_abs_y", "sum_abs_theta",
    "sum_sq_x", "sum_sq_y", "sum_sq_theta",
    "max_abs_x", "max_abs_y", "max_abs_theta",
    "sum_u2", "last_u2", "max_wheel", "min_saturation",
)

_PI = math.pi
_TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def _wrap(a: float) -> float:
    return _PI - (_PI - a) % _TWO_PI


@njit(cache=True)
def control_law(
    yx: float, yy: float, yt: float,
    r0x: float, r0y: float, r0t: float,
    r1x: float, r1y: float, r1t: float,
    kx: float, ky: float, kt: float,
    ts: float, exact: bool, wmax: float, l: float, rw: float,
) -> tuple[float, float, float, float, float, float, float, float]:  # pragma: no cover - compiled
    """One step of the paper's controller for one measured pose Y (m, m, rad).

    ``v = K (Y_ref(t) − Y) + (Y_ref(t+Ts) − Y_ref(t)) / Ts`` (angles wrapped), then the body twist
    that realises it over the sample (SE(2)-exact when ``exact``, else ``R(Y_θ)ᵀ v``), scaled as a
    whole to the wheel-speed limit ``wmax`` (rad/s, ≤ 0: none), and the wheel speeds ``J⁺ ξ``.
    Returns (ω_FL, ω_FR, ω_RL, ω_RR) in rad/s, the scale factor, and v (m/s, m/s, rad/s).
    """
    vx = kx * (r0x - yx) + (r1x - r0x) / ts
    vy = ky * (r0y - yy) + (r1y - r0y) / ts
    vt = kt * _wrap(r0t - yt) + _wrap(r1t - r0t) / ts
    c, s = math.cos(yt), math.sin(yt)
    if exact:
        dx, dy = vx * ts, vy * ts
        dxb = c * dx + s * dy
        dyb = -s * dx + c * dy
        phi = _wrap((yt + vt * ts) - yt)
        half = 0.5 * phi
        h2 = half * half
        if abs(half) < 0.01:  # (h/tan h) by its series: exact to rounding here
            a = 1.0 - h2 * (1.0 / 3.0 + h2 * (1.0 / 45.0 + h2 * (2.0 / 945.0)))
        else:
            a = half * math.cos(half) / math.sin(half)
        bx = (a * dxb + half * dyb) / ts
        by = (-half * dxb + a * dyb) / ts
        bt = phi / ts
    else:
        bx = c * vx + s * vy
        by = -s * vx + c * vy
        bt = vt
    scale = 1.0
    if wmax > 0.0:
        peak = (abs(bx) + abs(by) + l * abs(bt)) / rw
        if peak > wmax:
            scale = wmax / peak
    bx *= scale
    by *= scale
    bt *= scale
    return (
        (bx - by - l * bt) / rw,
        (bx + by + l * bt) / rw,
        (bx + by - l * bt) / rw,
        (bx - by + l * bt) / rw,
        scale,
        vx,
        vy,
        vt,
    )


@njit(cache=True, parallel=True)
def track_kernel(
    ref: np.ndarray,
    group: np.ndarray,
    k0: int,
    x: np.ndarray,
    noise: np.ndarray,
    factor: np.ndarray,
    gains: np.ndarray,
    ts: float,
    exact: bool,
    wmax: float,
    l: float,
    rw: float,
    store: bool,
    state: np.ndarray,
    meas: np.ndarray,
    wheels: np.ndarray,
    sat: np.ndarray,
    acc: np.ndarray,
) -> None:  # pragma: no cover - compiled; covered through simulation tests
    """Advance R runs over n samples, in place.

    Parameters
    ----------
    ref : (G, M, 3)
        Reference poses of G distinct references at samples 0 … M−1 (m, m, rad).
    group : (R,) int
        Which reference each run tracks.
    k0 : int
        Index of the first sample of this chunk in ``ref``; samples k0 … k0+n−1 are processed and
        ``ref[:, k0 + n]`` must exist (the feed-forward of the last one).
    x : (R, 3)
        True state at sample k0 (m, m, rad); overwritten with the state at k0 + n.
    noise : (R, n, 3)
        Standard-normal draws z of the chunk; the measurement noise is ``e = factor @ z``.
    factor : (3, 3)
        A square root of the noise covariance W (m, m, rad).
    gains : (3,)
        K = −poles (1/s).
    ts : float
        Sample time (s).
    exact : bool
        SE(2)-exact discretisation (True) or the paper's ``B(Y_θ)⁺ v`` (False).
    wmax : float
        Wheel-speed limit (rad/s), or ≤ 0 for none.
    l, rw : float
        l = l_x + l_y and the wheel radius (m).
    store : bool
        Whether to write the per-sample outputs.
    state, meas : (R, n, 3); wheels : (R, n, 4); sat : (R, n)
        Per-sample outputs (written when ``store``).
    acc : (R, 13)
        Accumulators, see :data:`ACC_FIELDS` (updated).
    """
    runs = x.shape[0]
    n = noise.shape[1]
    kx, ky, kt = gains[0], gains[1], gains[2]
    f00, f01, f02 = factor[0, 0], factor[0, 1], factor[0, 2]
    f10, f11, f12 = factor[1, 0], factor[1, 1], factor[1, 2]
    f20, f21, f22 = factor[2, 0], factor[2, 1], factor[2, 2]
    for r in prange(runs):
        g = group[r]
        px, py, pt = x[r, 0], x[r, 1], x[r, 2]
        for j in range(n):
            k = k0 + j
            r0x, r0y, r0t = ref[g, k, 0], ref[g, k, 1], ref[g, k, 2]
            r1x, r1y, r1t = ref[g, k + 1, 0], ref[g, k + 1, 1], ref[g, k + 1, 2]
            z0, z1, z2 = noise[r, j, 0], noise[r, j, 1], noise[r, j, 2]
            yx = px + ((z0 * f00 + z1 * f01) + z2 * f02)
            yy = py + ((z0 * f10 + z1 * f11) + z2 * f12)
            yt = pt + ((z0 * f20 + z1 * f21) + z2 * f22)
            u1, u2, u3, u4, scale, _, _, _ = control_law(
                yx, yy, yt, r0x, r0y, r0t, r1x, r1y, r1t, kx, ky, kt, ts, exact, wmax, l, rw
            )
            # tracking statistics against the true state
            ex, ey, et = r0x - px, r0y - py, _wrap(r0t - pt)
            aex, aey, aet = abs(ex), abs(ey), abs(et)
            acc[r, 0] += aex
            acc[r, 1] += aey
            acc[r, 2] += aet
            acc[r, 3] += ex * ex
            acc[r, 4] += ey * ey
            acc[r, 5] += et * et
            acc[r, 6] = max(acc[r, 6], aex)
            acc[r, 7] = max(acc[r, 7], aey)
            acc[r, 8] = max(acc[r, 8], aet)
            u2sum = u1 * u1 + u2 * u2 + u3 * u3 + u4 * u4
            acc[r, 9] += u2sum * ts
            acc[r, 10] = u2sum * ts
            acc[r, 11] = max(acc[r, 11], max(max(abs(u1), abs(u2)), max(abs(u3), abs(u4))))
            acc[r, 12] = min(acc[r, 12], scale)
            if store:
                state[r, j, 0], state[r, j, 1], state[r, j, 2] = px, py, pt
                meas[r, j, 0], meas[r, j, 1], meas[r, j, 2] = yx, yy, yt
                wheels[r, j, 0], wheels[r, j, 1], wheels[r, j, 2], wheels[r, j, 3] = u1, u2, u3, u4
                sat[r, j] = scale
            # the plant: body twist J u held over the sample, integrated exactly on SE(2)
            wx = 0.25 * rw * (u1 + u2 + u3 + u4)
            wy = 0.25 * rw * (-u1 + u2 + u3 - u4)
            wt = 0.25 * rw / l * (-u1 + u2 - u3 + u4)
            phi2 = wt * ts
            if abs(phi2) < 0.02:  # sin φ/φ and (1 − cos φ)/φ by their series: exact to rounding here
                p2 = phi2 * phi2
                sa = 1.0 - p2 * (1.0 / 6.0 - p2 * (1.0 / 120.0 - p2 * (1.0 / 5040.0 - p2 / 362880.0)))
                sb = phi2 * (0.5 - p2 * (1.0 / 24.0 - p2 * (1.0 / 720.0 - p2 / 40320.0)))
            else:
                sa = math.sin(phi2) / phi2
                sb = (1.0 - math.cos(phi2)) / phi2
            mx = (sa * wx - sb * wy) * ts
            my = (sb * wx + sa * wy) * ts
            c2, s2 = math.cos(pt), math.sin(pt)
            px += c2 * mx - s2 * my
            py += s2 * mx + c2 * my
            pt = _wrap(pt + phi2)
        x[r, 0], x[r, 1], x[r, 2] = px, py, pt
