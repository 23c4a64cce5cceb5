"""A compute floor for the batch simulator: the per-step arithmetic of the closed loop, and no more.

``python bench/floor.py`` prints a check of the normal generator and the table rows: the floor for
1,000 runs x 12,401 steps with all of numba's threads and with one, and its normal draws alone. ``rows()`` gives the
same rows to ``bench/bench.py``, so the benchmark can print "our batch costs X x the floor".

Per robot-step the floor does what :func:`mecanum.kernel.loop._track` does for the paper's settings
(exact discretisation, no wheel-speed limit, no estimator, no slip, no wheel noise, nothing stored):

1. three standard normals drawn in the kernel: xoshiro256+ and Marsaglia & Tsang's 256-layer
   ziggurat (tables computed at import, below), one generator per run seeded with splitmix64;
2. the measurement ``Y = X + L z`` with a 3x3 lower-triangular L (the square root of
   W = diag(0.01, 0.01, 0.001); the zero entries are multiplied too, as in the kernel);
3. the reference at t_k and t_{k+1}: a straight line along x at constant speed and a constant
   heading, computed arithmetically (t_{k+1}'s pose is carried over as t_k's of the next step);
4. the control law of ``control_law(..., exact=True)``: gains 2.5, 2.5, 20, the SE(2) logarithm
   with the series of (h / tan h) for |h| < 0.01, then the four wheel speeds J+ xi
   (r = 0.1 m, l = 0.55 m, no limit);
5. the accumulators: sum |e_i|, sum e_i^2, max |e_i| per axis and sum ||u||^2;
6. the body twist J u and the exact SE(2) step of ``_se2_step`` (series for |phi| < 0.02).

It is the *least* code for that: state and accumulators are local variables (written out once per run),
the kernel's divisions (by Ts, by r, in the series) are multiplications by reciprocals, the Ts that
``control_law`` multiplies in and divides out again is left out, and angles are wrapped by a branch
that is (almost) never taken instead of a floating-point modulo. The results agree with the
kernel's to rounding (relative 1e-13 on the accumulators of a 12,401-step run fed the same draws),
not bit for bit. Self-contained (numpy + numba): it does not import the package.

Where its time goes (one thread, this machine): ~8 ns per step for the three normals, ~15-20 ns
for the two sin/cos pairs (libm calls, with the spills around them), the rest for the ~120 flops.
Each step waits on the previous one (heading -> measurement -> sin/cos -> wheels -> heading), but
advancing 2 or 4 runs at once per thread measured no faster: the loop is throughput-bound.
"""

from __future__ import annotations

import math
import statistics
import time
import types

import numba
import numpy as np
from numba import njit, prange

__all__ = [
    "OUT_FIELDS", "ZIG_R", "draw_normals", "floor_kernel", "floor_kernel_serial", "normals_kernel", "rows",
    "run_seeds", "median_time",
]

# --------------------------------------------------------------------------------------------------
# The ziggurat tables (Marsaglia & Tsang 2000, 256 layers, 52-bit uniforms as in numpy's generator)
# --------------------------------------------------------------------------------------------------

_LAYERS = 256
_M52 = float(2**52)


def _f(x: float) -> float:
    return math.exp(-0.5 * x * x)


def _closing_error(r: float) -> float:
    """Run the ziggurat recurrence from the base at r; the top layer's area minus v (0 at the r we want)."""
    v = r * _f(r) + math.sqrt(0.5 * math.pi) * math.erfc(r / math.sqrt(2.0))  # area of each layer
    x = r
    for _ in range(_LAYERS - 2):  # x_{254}, ..., x_1
        y = v / x + _f(x)
        if y >= 1.0:  # ran out of height: r is too small
            return -1.0
        x = math.sqrt(-2.0 * math.log(y))
    return x * (1.0 - _f(x)) - v


def _ziggurat_tables() -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """r, and the tables k (52-bit thresholds), w, f indexed by layer 0 (base + tail) ... 255.

    r is found by bisection so that the 256 layers of equal area close exactly at the mode
    (3.65415288536101, Marsaglia & Tsang's value), then the tables follow their ``zigset``:
    layer i >= 1 is the rectangle [0, x_i] x [f(x_i), f(x_{i-1})], accepted outright when
    ``u < x_{i-1} / x_i``; layer 0 is the base strip of width v / f(r), tail included.
    """
    lo, hi = 3.0, 4.5
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _closing_error(mid) < 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 4e-16 * hi:
            break
    r = 0.5 * (lo + hi)
    v = r * _f(r) + math.sqrt(0.5 * math.pi) * math.erfc(r / math.sqrt(2.0))
    x = np.empty(_LAYERS)  # x[i]: right edge of layer i >= 1 (x[255] = r, the widest)
    x[0] = 0.0
    x[_LAYERS - 1] = r
    for i in range(_LAYERS - 1, 1, -1):
        x[i - 1] = math.sqrt(-2.0 * math.log(v / x[i] + _f(x[i])))
    k = np.empty(_LAYERS, dtype=np.int64)
    w = np.empty(_LAYERS)
    f = np.empty(_LAYERS)
    q = v / _f(r)  # width of the base strip
    k[0] = int(r / q * _M52)
    w[0] = q / _M52
    f[0] = 1.0
    k[1] = 0  # the top layer: no rectangle inside the curve
    for i in range(1, _LAYERS):
        w[i] = x[i] / _M52
        f[i] = _f(x[i])
        if i >= 2:
            k[i] = int(x[i - 1] / x[i] * _M52)
    return r, k, w, f


ZIG_R, _K, _W, _F = _ziggurat_tables()
#: The hot path reads 512-entry tables indexed by the top 9 bits (layer and sign), so the sign costs
#: nothing: entry j is layer j >> 1, negative when j is odd.
_K2 = np.repeat(_K, 2)
_W2 = np.repeat(_W, 2) * np.tile([1.0, -1.0], _LAYERS)
_FI = _F
_INV_R = 1.0 / ZIG_R

_U1 = np.uint64(1)
_U3 = np.uint64(3)
_U11 = np.uint64(11)
_U17 = np.uint64(17)
_U19 = np.uint64(19)
_U27 = np.uint64(27)
_U30 = np.uint64(30)
_U31 = np.uint64(31)
_U45 = np.uint64(45)
_U55 = np.uint64(55)
_MASK52 = np.uint64((1 << 52) - 1)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_SM1 = np.uint64(0xBF58476D1CE4E5B9)
_SM2 = np.uint64(0x94D049BB133111EB)
_TWO_M53 = 2.0**-53


@njit(cache=True, inline="always")
def _splitmix64(x: np.uint64) -> tuple[np.uint64, np.uint64]:  # pragma: no cover - compiled
    """(next state, output) of splitmix64."""
    x = x + _GOLDEN
    z = x
    z = (z ^ (z >> _U30)) * _SM1
    z = (z ^ (z >> _U27)) * _SM2
    return x, z ^ (z >> _U31)


@njit(cache=True, inline="always")
def _seed(seed: np.uint64) -> tuple[np.uint64, np.uint64, np.uint64, np.uint64]:  # pragma: no cover
    """xoshiro256+ state: four splitmix64 outputs from ``seed``."""
    x, s0 = _splitmix64(seed)
    x, s1 = _splitmix64(x)
    x, s2 = _splitmix64(x)
    x, s3 = _splitmix64(x)
    return s0, s1, s2, s3


@njit(cache=True, inline="always")
def _next(s0: np.uint64, s1: np.uint64, s2: np.uint64, s3: np.uint64):  # pragma: no cover - compiled
    """xoshiro256+: (64-bit output, new state). Its lowest 3 bits are weak; they are never used."""
    out = s0 + s3
    t = s1 << _U17
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << _U45) | (s3 >> _U19)
    return out, s0, s1, s2, s3


@njit(cache=True)
def _normal_slow(j: np.uint64, rabs: np.int64, s0: np.uint64, s1: np.uint64, s2: np.uint64, s3: np.uint64):  # pragma: no cover
    """The ziggurat's rare branch (0.8 % of draws) for the candidate (j, rabs): the wedge test, or
    the tail beyond r (Marsaglia's exponential method), and fresh candidates until one is accepted."""
    while True:
        i = np.int64(j >> _U1)
        x = rabs * _W2[j]
        if i == 0:  # base strip outside the rectangle: the tail |z| > r
            while True:
                u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
                xx = -_INV_R * math.log1p(-(np.float64(u >> _U11) * _TWO_M53))
                u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
                yy = -math.log1p(-(np.float64(u >> _U11) * _TWO_M53))
                if yy + yy > xx * xx:
                    z = ZIG_R + xx
                    return (-z if j & _U1 else z), s0, s1, s2, s3
        u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
        if _FI[i] + (_FI[i - 1] - _FI[i]) * (np.float64(u >> _U11) * _TWO_M53) < math.exp(-0.5 * x * x):
            return x, s0, s1, s2, s3
        u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
        j = u >> _U55
        rabs = np.int64((u >> _U3) & _MASK52)
        if rabs < _K2[j]:
            return rabs * _W2[j], s0, s1, s2, s3


@njit(cache=True, inline="always")
def _normal(s0: np.uint64, s1: np.uint64, s2: np.uint64, s3: np.uint64):  # pragma: no cover - compiled
    """One standard normal and the new generator state: bits 63..55 pick the layer and the sign,
    bits 54..3 are the 52-bit uniform; 99.2 % of draws are one table compare and one multiply."""
    u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
    j = u >> _U55
    rabs = np.int64((u >> _U3) & _MASK52)
    if rabs < _K2[j]:
        return rabs * _W2[j], s0, s1, s2, s3
    return _normal_slow(j, rabs, s0, s1, s2, s3)


# --------------------------------------------------------------------------------------------------
# The floor
# --------------------------------------------------------------------------------------------------

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI
_THREE_PI = 3.0 * math.pi

TS = 0.01  # s
KX, KY, KT = 2.5, 2.5, 20.0  # 1/s
RW = 0.1  # m, wheel radius
L = 0.55  # m, lx + ly
SPEED = 1.0  # m/s along x
#: The lower-triangular factor of W = diag(0.01, 0.01, 0.001) (m, m, rad).
F00, F10, F11, F20, F21, F22 = 0.1, 0.0, 0.1, 0.0, 0.0, math.sqrt(0.001)

_INV_TS = 1.0 / TS
_INV_RW = 1.0 / RW
_J_XY = 0.25 * RW
_J_T = 0.25 * RW / L

#: Columns of the floor's output, per run.
OUT_FIELDS = (
    "sum_abs_x", "sum_abs_y", "sum_abs_theta", "sum_sq_x", "sum_sq_y", "sum_sq_theta",
    "max_abs_x", "max_abs_y", "max_abs_theta", "sum_u2", "x", "y", "theta",
)


@njit(cache=True, inline="always")
def _wrap(a: float) -> float:  # pragma: no cover - compiled
    """a wrapped to [-pi, pi]: a branch that is (almost) never taken.

    Written as a loop so that the compiler keeps it a branch: as an ``if``, LLVM turns it into a
    select, which puts the reduction's latency on the loop's critical path (+20 ns per step here).
    For pi < |a| <= 3 pi, one +-2 pi is exact (Sterbenz); beyond, a - 2 pi round(a / 2 pi).
    """
    while a > _PI or a < -_PI:
        if a > _THREE_PI or a < -_THREE_PI:
            a -= _TWO_PI * np.rint(a * _INV_TWO_PI)
        elif a > 0.0:
            a -= _TWO_PI
        else:
            a += _TWO_PI
    return a


def _floor(runs: int, steps: int, seeds: np.ndarray, heading: float = 0.0, lateral: float = 0.0) -> np.ndarray:  # pragma: no cover
    """Closed loop of ``runs`` robots over ``steps`` samples; returns (runs, 13), see OUT_FIELDS.

    Run r's generator is seeded with splitmix64 from ``seeds[r]`` (``run_seeds`` gives the run
    indices). The reference is (SPEED t, ``lateral``, ``heading``); each robot starts on it.
    """
    out = np.empty((runs, 13))
    for r in prange(runs):
        s0, s1, s2, s3 = _seed(np.uint64(seeds[r]))
        px, py, pt = 0.0, lateral, heading
        r0x, r0y, r0t = 0.0, lateral, heading
        sax = say = sat = sqx = sqy = sqt = mx = my = mt = su = 0.0
        for k in range(steps):
            # the reference at t_{k+1} (t_k's is the previous step's)
            r1x, r1y, r1t = SPEED * ((k + 1) * TS), lateral, heading
            # the measurement Y = X + L z
            z0, s0, s1, s2, s3 = _normal(s0, s1, s2, s3)
            z1, s0, s1, s2, s3 = _normal(s0, s1, s2, s3)
            z2, s0, s1, s2, s3 = _normal(s0, s1, s2, s3)
            yx = px + z0 * F00
            yy = py + (z0 * F10 + z1 * F11)
            yt = pt + ((z0 * F20 + z1 * F21) + z2 * F22)
            # control_law(exact=True): v = K (Y_ref - Y) + dY_ref / Ts, then the SE(2) logarithm
            vx = KX * (r0x - yx) + (r1x - r0x) * _INV_TS
            vy = KY * (r0y - yy) + (r1y - r0y) * _INV_TS
            vt = KT * _wrap(r0t - yt) + _wrap(r1t - r0t) * _INV_TS
            c, s = math.cos(yt), math.sin(yt)
            dxb = c * vx + s * vy  # the body-frame displacement over Ts, divided by Ts
            dyb = c * vy - s * vx
            phi = _wrap(vt * TS)
            half = 0.5 * phi
            if abs(half) < 0.01:
                h2 = half * half
                a = 1.0 - h2 * (1.0 / 3.0 + h2 * (1.0 / 45.0 + h2 * (2.0 / 945.0)))
            else:
                a = half * math.cos(half) / math.sin(half)
            bx = a * dxb + half * dyb
            by = a * dyb - half * dxb
            bt = phi * _INV_TS
            # wheel speeds J+ xi
            lb = L * bt
            u1 = (bx - by - lb) * _INV_RW
            u2 = (bx + by + lb) * _INV_RW
            u3 = (bx + by - lb) * _INV_RW
            u4 = (bx - by + lb) * _INV_RW
            # tracking statistics against the true state
            ex, ey, et = r0x - px, r0y - py, _wrap(r0t - pt)
            aex, aey, aet = abs(ex), abs(ey), abs(et)
            sax += aex
            say += aey
            sat += aet
            sqx += ex * ex
            sqy += ey * ey
            sqt += et * et
            mx = max(mx, aex)
            my = max(my, aey)
            mt = max(mt, aet)
            su += u1 * u1 + u2 * u2 + u3 * u3 + u4 * u4
            # the plant: body twist J u held over Ts, integrated exactly on SE(2) (_se2_step)
            wx = _J_XY * (u1 + u2 + u3 + u4)
            wy = _J_XY * (u2 + u3 - u1 - u4)
            wt = _J_T * (u2 + u4 - u1 - u3)
            ph = wt * TS
            if abs(ph) < 0.02:
                p2 = ph * ph
                sa = 1.0 - p2 * (1.0 / 6.0 - p2 * (1.0 / 120.0 - p2 * (1.0 / 5040.0 - p2 * (1.0 / 362880.0))))
                sb = ph * (0.5 - p2 * (1.0 / 24.0 - p2 * (1.0 / 720.0 - p2 * (1.0 / 40320.0))))
            else:
                sa = math.sin(ph) / ph
                sb = (1.0 - math.cos(ph)) / ph
            dx = (sa * wx - sb * wy) * TS
            dy = (sb * wx + sa * wy) * TS
            cp, sp = math.cos(pt), math.sin(pt)
            px += cp * dx - sp * dy
            py += sp * dx + cp * dy
            pt = _wrap(pt + ph)
            r0x, r0y, r0t = r1x, r1y, r1t
        o = out[r]
        o[0], o[1], o[2], o[3], o[4], o[5] = sax, say, sat, sqx, sqy, sqt
        o[6], o[7], o[8], o[9] = mx, my, mt, su * TS
        o[10], o[11], o[12] = px, py, pt
    return out


#: The floor, parallel over runs (numba's threads).
floor_kernel = njit(parallel=True, cache=True)(_floor)
_serial = types.FunctionType(_floor.__code__, _floor.__globals__, "floor_kernel_serial", _floor.__defaults__)
_serial.__qualname__ = "floor_kernel_serial"
_serial.__doc__ = _floor.__doc__
#: The same code compiled serially (the 1-thread figure).
floor_kernel_serial = njit(cache=True, nogil=True)(_serial)


@njit(cache=True)
def normals_kernel(runs: int, steps: int, seeds: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Only the floor's noise: 3 normals per robot-step, summed per run (serial)."""
    out = np.empty(runs)
    for r in range(runs):
        s0, s1, s2, s3 = _seed(np.uint64(seeds[r]))
        acc = 0.0
        for _ in range(steps):
            z0, s0, s1, s2, s3 = _normal(s0, s1, s2, s3)
            z1, s0, s1, s2, s3 = _normal(s0, s1, s2, s3)
            z2, s0, s1, s2, s3 = _normal(s0, s1, s2, s3)
            acc += (z0 + z1) + z2
        out[r] = acc
    return out


@njit(cache=True)
def draw_normals(n: int, seed: int) -> np.ndarray:  # pragma: no cover - compiled
    """n draws of the floor's generator, seeded like run ``seed``."""
    s0, s1, s2, s3 = _seed(np.uint64(seed))
    z = np.empty(n)
    for i in range(n):
        z[i], s0, s1, s2, s3 = _normal(s0, s1, s2, s3)
    return z


def run_seeds(runs: int, base: int = 0) -> np.ndarray:
    """The seeds of runs 0 … runs−1: their indices (plus ``base``)."""
    return np.arange(base, base + runs, dtype=np.uint64)


# --------------------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------------------


def median_time(fn, repeats: int) -> float:
    """Median wall time (s) of ``repeats`` calls of ``fn`` (also used by bench/bench.py)."""
    times = []
    for _ in range(max(repeats, 1)):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def rows(repeats: int, runs: int = 1000, steps: int = 12401) -> list[tuple[str, str, str, str]]:
    """Table rows (benchmark, figure, target, comparison): the median wall time of the floor for
    ``runs`` x ``steps`` with 1 thread and with all of numba's threads, and ns per robot-step."""
    seeds = run_seeds(runs)
    cores = numba.config.NUMBA_NUM_THREADS
    n = runs * steps
    # heading and lateral offset passed as run-time values, as the kernel reads its reference from
    # memory (left to their defaults, numba would fold them into the code as constants)
    floor_kernel_serial(2, 10, seeds[:2], 0.0, 0.0)  # compile / load from the cache
    normals_kernel(2, 10, seeds[:2])
    previous = numba.get_num_threads()
    numba.set_num_threads(cores)
    try:
        floor_kernel(2, 10, seeds[:2], 0.0, 0.0)
        t_all = median_time(lambda: floor_kernel(runs, steps, seeds, 0.0, 0.0), repeats)
    finally:
        numba.set_num_threads(previous)
    t_one = median_time(lambda: floor_kernel_serial(runs, steps, seeds, 0.0, 0.0), repeats)
    t_noise = median_time(lambda: normals_kernel(runs, steps, seeds), repeats)
    label = f"compute floor, {runs:,} runs x {steps:,} steps"
    return [
        (f"{label} ({cores} threads)", f"{t_all:.3f} s", "",
         f"{t_all / n * 1e9:.1f} ns per robot-step ({n / t_all / 1e6:.1f} M robot-steps/s)"),
        (f"{label} (1 thread)", f"{t_one:.3f} s", "",
         f"{t_one / n * 1e9:.1f} ns per robot-step ({n / t_one / 1e6:.1f} M robot-steps/s)"),
        ("  of which: the 3 normal draws (xoshiro256+ ziggurat, 1 thread)", f"{t_noise:.3f} s", "",
         f"{t_noise / n * 1e9:.1f} ns per robot-step, {100 * t_noise / t_one:.0f} % of the floor"),
    ]


def _check_normals(n: int = 1_000_000) -> str:
    z = draw_normals(n, 12345)
    m = z.mean()
    d = z - m
    var = (d * d).mean()
    kurt = (d**4).mean() / (var * var)
    tail = np.mean(np.abs(z) > ZIG_R)
    expected = math.erfc(ZIG_R / math.sqrt(2.0))
    return (f"normals, {n:,} draws: mean {m:+.4f} (0 ± {1 / math.sqrt(n):.4f}), std {math.sqrt(var):.4f}, "
            f"kurtosis {kurt:.4f} (3 ± {math.sqrt(24 / n):.4f}), P(|z| > r = {ZIG_R:.4f}) "
            f"{tail:.2e} (expected {expected:.2e})")


if __name__ == "__main__":
    print(_check_normals())
    table = rows(5)
    widths = [max(len(r[i]) for r in table + [("benchmark", "figure", "target", "comparison")]) for i in range(4)]
    print("  ".join(h.ljust(w) for h, w in zip(("benchmark", "figure", "target", "comparison"), widths)))
    print("  ".join("-" * w for w in widths))
    for r in table:
        print("  ".join([r[0].ljust(widths[0]), r[1].rjust(widths[1]), r[2].ljust(widths[2]), r[3]]))
