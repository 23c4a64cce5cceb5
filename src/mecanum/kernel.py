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
import types

import numpy as np
from numba import njit, prange

__all__ = ["ACC_FIELDS", "control_law", "track_kernel", "track_kernel_serial"]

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
    ts: float, exact: bool, wmax: float, l: float, rw: float, efficiency: float = 1.0,
) -> tuple[float, float, float, float, float, float, float, float]:  # pragma: no cover - compiled
    """One step of the paper's controller for one measured pose Y (m, m, rad).

    ``v = K (Y_ref(t) − Y) + (Y_ref(t+Ts) − Y_ref(t)) / Ts`` (angles wrapped), then the body twist
    that realises it over the sample (SE(2)-exact when ``exact``, else ``R(Y_θ)ᵀ v``), divided by the
    wheels' estimated ``efficiency`` (1 without an estimator), scaled as a whole to the wheel-speed
    limit ``wmax`` (rad/s, ≤ 0: none), and the wheel speeds ``J⁺ ξ``.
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
    if efficiency != 1.0:
        bx /= efficiency
        by /= efficiency
        bt /= efficiency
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


@njit(cache=True)
def _ekf_update(xh: np.ndarray, P: np.ndarray, yx: float, yy: float, yt: float, cov: np.ndarray, K: np.ndarray) -> None:  # pragma: no cover
    """EKF correction with a measured pose, in place (see :func:`mecanum.estimation.ekf_update`).

    ``K`` is (4, 3) scratch space. S = P₃ₓ₃ + W is inverted by cofactors (it is symmetric).
    """
    nu0, nu1, nu2 = yx - xh[0], yy - xh[1], _wrap(yt - xh[2])
    sa = P[0, 0] + cov[0, 0] + 1e-15
    sb = 0.5 * (P[0, 1] + P[1, 0]) + 0.5 * (cov[0, 1] + cov[1, 0])
    sc = 0.5 * (P[0, 2] + P[2, 0]) + 0.5 * (cov[0, 2] + cov[2, 0])
    sd = P[1, 1] + cov[1, 1] + 1e-15
    se = 0.5 * (P[1, 2] + P[2, 1]) + 0.5 * (cov[1, 2] + cov[2, 1])
    sf = P[2, 2] + cov[2, 2] + 1e-15
    c00 = sd * sf - se * se
    c01 = sc * se - sb * sf
    c02 = sb * se - sc * sd
    c11 = sa * sf - sc * sc
    c12 = sb * sc - sa * se
    c22 = sa * sd - sb * sb
    det = sa * c00 + sb * c01 + sc * c02
    for i in range(4):
        p0, p1, p2 = P[i, 0], P[i, 1], P[i, 2]
        K[i, 0] = (p0 * c00 + p1 * c01 + p2 * c02) / det
        K[i, 1] = (p0 * c01 + p1 * c11 + p2 * c12) / det
        K[i, 2] = (p0 * c02 + p1 * c12 + p2 * c22) / det
    for i in range(4):
        xh[i] += K[i, 0] * nu0 + K[i, 1] * nu1 + K[i, 2] * nu2
    xh[2] = _wrap(xh[2])
    # P ← (I − K H) P, then symmetrised; rows 0..2 of the old P are needed for every row
    r00, r01, r02, r03 = P[0, 0], P[0, 1], P[0, 2], P[0, 3]
    r10, r11, r12, r13 = P[1, 0], P[1, 1], P[1, 2], P[1, 3]
    r20, r21, r22, r23 = P[2, 0], P[2, 1], P[2, 2], P[2, 3]
    for i in range(4):
        k0, k1, k2 = K[i, 0], K[i, 1], K[i, 2]
        P[i, 0] -= k0 * r00 + k1 * r10 + k2 * r20
        P[i, 1] -= k0 * r01 + k1 * r11 + k2 * r21
        P[i, 2] -= k0 * r02 + k1 * r12 + k2 * r22
        P[i, 3] -= k0 * r03 + k1 * r13 + k2 * r23
    for i in range(4):
        for j in range(i + 1, 4):
            m = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = m
            P[j, i] = m


@njit(cache=True)
def _se2_step(px: float, py: float, pt: float, wx: float, wy: float, wt: float, ts: float) -> tuple[float, float, float]:  # pragma: no cover
    """Exact pose after holding the body twist (wx, wy, wt) for ts (see kinematics.se2_exp_step)."""
    phi = wt * ts
    if abs(phi) < 0.02:  # sin φ/φ and (1 − cos φ)/φ by their series: exact to rounding here
        p2 = phi * phi
        sa = 1.0 - p2 * (1.0 / 6.0 - p2 * (1.0 / 120.0 - p2 * (1.0 / 5040.0 - p2 / 362880.0)))
        sb = phi * (0.5 - p2 * (1.0 / 24.0 - p2 * (1.0 / 720.0 - p2 / 40320.0)))
    else:
        sa = math.sin(phi) / phi
        sb = (1.0 - math.cos(phi)) / phi
    mx = (sa * wx - sb * wy) * ts
    my = (sb * wx + sa * wy) * ts
    c, s = math.cos(pt), math.sin(pt)
    return px + (c * mx - s * my), py + (s * mx + c * my), _wrap(pt + phi)


@njit(cache=True)
def _ekf_predict(
    xh: np.ndarray, P: np.ndarray, u1: float, u2: float, u3: float, u4: float,
    ts: float, l: float, rw: float, qxy: float, qt: float, walk2: float, FP: np.ndarray,
) -> None:  # pragma: no cover
    """EKF propagation with the commanded wheel speeds, in place (see estimation.ekf_predict).

    F = I except F[0,2], F[1,2] (rotation of the displacement) and F[0..2, 3] (efficiency); ``FP`` is
    (4, 4) scratch space.
    """
    wx = 0.25 * rw * (u1 + u2 + u3 + u4)
    wy = 0.25 * rw * (-u1 + u2 + u3 - u4)
    wt = 0.25 * rw / l * (-u1 + u2 - u3 + u4)
    kap = xh[3]
    c, s = math.cos(xh[2]), math.sin(xh[2])
    nx, ny, nt = _se2_step(xh[0], xh[1], xh[2], kap * wx, kap * wy, kap * wt, ts)
    f02, f12 = -(ny - xh[1]), nx - xh[0]
    f03, f13, f23 = (c * wx - s * wy) * ts, (s * wx + c * wy) * ts, wt * ts
    xh[0], xh[1], xh[2] = nx, ny, nt
    for j in range(4):  # FP = F P
        FP[0, j] = P[0, j] + f02 * P[2, j] + f03 * P[3, j]
        FP[1, j] = P[1, j] + f12 * P[2, j] + f13 * P[3, j]
        FP[2, j] = P[2, j] + f23 * P[3, j]
        FP[3, j] = P[3, j]
    for i in range(4):  # P = FP Fᵀ
        P[i, 0] = FP[i, 0] + FP[i, 2] * f02 + FP[i, 3] * f03
        P[i, 1] = FP[i, 1] + FP[i, 2] * f12 + FP[i, 3] * f13
        P[i, 2] = FP[i, 2] + FP[i, 3] * f23
        P[i, 3] = FP[i, 3]
    P[0, 0] += qxy
    P[1, 1] += qxy
    P[2, 2] += qt
    P[3, 3] += walk2


def _track(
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
    model: np.ndarray,
    cov: np.ndarray,
    xhat: np.ndarray,
    pcov: np.ndarray,
    wnoise: np.ndarray,
    est: np.ndarray,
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
    model : (6,)
        [kalman (0/1), q_xy, q_θ, slip walk², plant slip (fraction of wheel speed lost), plant
        wheel-speed noise std (rad/s)].
    cov : (3, 3)
        W, for the filter's update.
    xhat, pcov : (R, 4), (R, 4, 4)
        The filter's estimate (x, y, θ, κ) and covariance, updated in place (used when kalman).
    wnoise : (R, n, 4)
        Standard-normal draws of the plant's wheel-speed noise (read when its std > 0).
    est : (R, n, 3)
        The pose the controller used, per sample (written when ``store``).
    """
    runs = x.shape[0]
    n = noise.shape[1]
    kx, ky, kt = gains[0], gains[1], gains[2]
    f00, f01, f02 = factor[0, 0], factor[0, 1], factor[0, 2]
    f10, f11, f12 = factor[1, 0], factor[1, 1], factor[1, 2]
    f20, f21, f22 = factor[2, 0], factor[2, 1], factor[2, 2]
    kalman = model[0] > 0.5
    qxy, qt, walk2 = model[1], model[2], model[3]
    eff, wstd = 1.0 - model[4], model[5]
    for r in prange(runs):
        g = group[r]
        px, py, pt = x[r, 0], x[r, 1], x[r, 2]
        scratch_k = np.empty((4, 3))
        scratch_fp = np.empty((4, 4))
        for j in range(n):
            k = k0 + j
            r0x, r0y, r0t = ref[g, k, 0], ref[g, k, 1], ref[g, k, 2]
            r1x, r1y, r1t = ref[g, k + 1, 0], ref[g, k + 1, 1], ref[g, k + 1, 2]
            z0, z1, z2 = noise[r, j, 0], noise[r, j, 1], noise[r, j, 2]
            yx = px + ((z0 * f00 + z1 * f01) + z2 * f02)
            yy = py + ((z0 * f10 + z1 * f11) + z2 * f12)
            yt = pt + ((z0 * f20 + z1 * f21) + z2 * f22)
            if kalman:
                _ekf_update(xhat[r], pcov[r], yx, yy, yt, cov, scratch_k)
                cx, cy, ct = xhat[r, 0], xhat[r, 1], xhat[r, 2]
                kap = min(max(xhat[r, 3], 0.5), 1.5)
            else:
                cx, cy, ct, kap = yx, yy, yt, 1.0
            u1, u2, u3, u4, scale, _, _, _ = control_law(
                cx, cy, ct, r0x, r0y, r0t, r1x, r1y, r1t, kx, ky, kt, ts, exact, wmax, l, rw, kap
            )
            if kalman:
                _ekf_predict(xhat[r], pcov[r], u1, u2, u3, u4, ts, l, rw, qxy, qt, walk2, scratch_fp)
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
                est[r, j, 0], est[r, j, 1], est[r, j, 2] = cx, cy, ct
            # the plant: the wheels turn at (1 − slip) u plus noise; body twist J u held over the
            # sample, integrated exactly on SE(2)
            a1, a2, a3, a4 = eff * u1, eff * u2, eff * u3, eff * u4
            if wstd > 0.0:
                a1 += wstd * wnoise[r, j, 0]
                a2 += wstd * wnoise[r, j, 1]
                a3 += wstd * wnoise[r, j, 2]
                a4 += wstd * wnoise[r, j, 3]
            wx = 0.25 * rw * (a1 + a2 + a3 + a4)
            wy = 0.25 * rw * (-a1 + a2 + a3 - a4)
            wt = 0.25 * rw / l * (-a1 + a2 - a3 + a4)
            px, py, pt = _se2_step(px, py, pt, wx, wy, wt, ts)
        x[r, 0], x[r, 1], x[r, 2] = px, py, pt


#: The kernel compiled for batches: parallel over runs (numba threads).
track_kernel = njit(cache=True, parallel=True)(_track)

# The same code compiled serially and without the GIL, for single runs: safe to call from many
# Python threads at once (numba's default threading layer does not allow concurrent parallel calls).
_serial = types.FunctionType(_track.__code__, _track.__globals__, "track_kernel_serial")
_serial.__qualname__ = "track_kernel_serial"
_serial.__doc__ = _track.__doc__
#: The kernel compiled serially, releasing the GIL (single runs).
track_kernel_serial = njit(cache=True, nogil=True)(_serial)
