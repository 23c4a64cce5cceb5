"""Tracking and delay statistics (the paper's Table 2 and Fig. 11).

For each axis i (x, y, θ) the error is ``e_i(k) = y_ref,i(k) − x_i(k)``; angle errors are wrapped
to (−π, π]. ``m_i`` is the mean of ``|e_i|`` and ``s_i`` the sample standard deviation of ``|e_i|``
(the paper's formula lacks its square root, see ``docs/assumptions.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum.model.kinematics import wrap_angle

__all__ = [
    "TrackingStatistics",
    "PAPER_TABLE2",
    "tracking_errors",
    "tracking_statistics",
    "ObstacleDelay",
    "obstacle_delays",
    "control_effort",
    "DELAY_TOLERANCE",
    "ON_TIME_TOLERANCE",
    "missions_on_time",
    "summarize_runs",
    "spread_stats",
    "on_time",
    "statistics_from_sums",
    "moments_from_sums",
]

#: Lateness (s) up to which a mission counts as on time in Monte Carlo statistics.
ON_TIME_TOLERANCE = 0.1

#: A delay (s) at or below which it counts as compensated.
DELAY_TOLERANCE = 1e-3

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TrackingStatistics:
    """Table-2 statistics.

    Attributes
    ----------
    mean_abs : tuple of 3 float
        m_x, m_y (m) and m_θ (rad).
    std_abs : tuple of 3 float
        s_x, s_y (m) and s_θ (rad).
    max_abs : tuple of 3 float
        Largest |e| per axis (m, m, rad).
    samples : int
        Number of samples N.
    """

    mean_abs: tuple[float, float, float]
    std_abs: tuple[float, float, float]
    max_abs: tuple[float, float, float]
    samples: int


#: The paper's Table 2 (m_i, s_i for x, y, θ), for side-by-side comparison.
PAPER_TABLE2 = TrackingStatistics(
    mean_abs=(1e-2, 9e-3, 8e-3), std_abs=(7.6e-3, 7.1e-3, 6.1e-3), max_abs=(np.nan,) * 3, samples=0
)


def tracking_errors(reference: ArrayLike, actual: ArrayLike) -> Array:
    """``reference − actual`` for poses (..., 3) in (m, m, rad), the angle difference wrapped."""
    e = np.asarray(reference, dtype=float) - np.asarray(actual, dtype=float)
    e[..., 2] = wrap_angle(e[..., 2])
    return e


def tracking_statistics(reference: ArrayLike, actual: ArrayLike) -> TrackingStatistics:
    """Table-2 statistics of ``actual`` against ``reference``, both (N, 3) pose arrays (m, m, rad)."""
    e = tracking_errors(reference, actual)
    if e.ndim != 2 or e.shape[0] < 2:
        raise ValueError(f"need at least two samples of shape (N, 3), got {e.shape}")
    a = np.abs(e)
    return statistics_from_sums(e.shape[0], a.sum(axis=0), (e * e).sum(axis=0), a.max(axis=0))


def moments_from_sums(samples: ArrayLike, sum_abs: ArrayLike, sum_sq: ArrayLike) -> tuple[Array, Array]:
    """m_i = Σ|e_i| / N and s_i = sqrt((Σe_i² − N m_i²) / (N − 1)) from the sums over N samples.

    Shapes broadcast: ``samples`` (...,), sums (..., 3); units those of e (m, m, rad).
    """
    n = np.asarray(samples, dtype=float)[..., None]
    mean = np.asarray(sum_abs, dtype=float) / n
    var = np.maximum(np.asarray(sum_sq, dtype=float) - n * mean * mean, 0.0) / np.maximum(n - 1, 1)
    return mean, np.sqrt(var)


def statistics_from_sums(samples: int, sum_abs: ArrayLike, sum_sq: ArrayLike, max_abs: ArrayLike) -> TrackingStatistics:
    """Table-2 statistics of one run from Σ|e_i|, Σe_i² and max|e_i| over ``samples`` samples."""
    mean, std = moments_from_sums(samples, sum_abs, sum_sq)
    return TrackingStatistics(
        mean_abs=tuple(float(v) for v in mean),
        std_abs=tuple(float(v) for v in std),
        max_abs=tuple(float(v) for v in np.asarray(max_abs, dtype=float)),
        samples=int(samples),
    )


def on_time(completed: ArrayLike, lateness: ArrayLike, tolerance: float = ON_TIME_TOLERANCE) -> NDArray[np.bool_]:
    """Whether a global mission is on time: completed within its horizon and at most ``tolerance``
    (s) late (``lateness`` in s). The one on-time rule of the package; shapes broadcast."""
    return np.asarray(completed, dtype=bool) & (np.asarray(lateness, dtype=float) <= tolerance)


def missions_on_time(delays: ArrayLike, tolerance: float = ON_TIME_TOLERANCE) -> NDArray[np.bool_]:
    """Whether each mission is on time: it arrived (its delay at arrival, s, is not NaN) at most
    ``tolerance`` (s) after its nominal end. The one per-mission rule of the package."""
    with np.errstate(invalid="ignore"):
        return np.asarray(delays, dtype=float) <= tolerance  # NaN (never arrived) compares False


@dataclass(frozen=True, slots=True)
class ObstacleDelay:
    """The delay one obstacle caused.

    Attributes
    ----------
    name : str
    met_at : float or None
        Time the obstacle first blocked the way (s); None if it never did.
    peak_delay : float
        Largest δ (s) from ``met_at`` until the next obstacle is met (or the end).
    peak_at : float or None
        Time of that peak (s).
    compensated_at : float or None
        First time after the peak, in the same window, at which δ ≤ the tolerance (s); None when
        the delay was not compensated before the next obstacle (or the end).
    """

    name: str
    met_at: float | None
    peak_delay: float
    peak_at: float | None
    compensated_at: float | None


def obstacle_delays(
    time: ArrayLike,
    delay: ArrayLike,
    met: list[tuple[str, float | None]],
    tolerance: float = DELAY_TOLERANCE,
) -> list[ObstacleDelay]:
    """Per obstacle, the peak of δ(t) and when it was compensated.

    ``time`` (s) and ``delay`` (s) are the run's samples; ``met`` gives each obstacle's name and the
    time it first blocked the way (None if never), in any order.
    """
    t = np.asarray(time, dtype=float)
    d = np.asarray(delay, dtype=float)
    starts = sorted(m for _, m in met if m is not None)
    out = []
    for name, start in met:
        if start is None:
            out.append(ObstacleDelay(name, None, 0.0, None, None))
            continue
        later = [s for s in starts if s > start]
        stop = later[0] if later else np.inf
        window = np.nonzero((t >= start) & (t < stop))[0]
        if window.size == 0:
            out.append(ObstacleDelay(name, start, 0.0, None, None))
            continue
        k = window[int(np.argmax(d[window]))]
        after = window[(window >= k) & (d[window] <= tolerance)]
        out.append(
            ObstacleDelay(
                name,
                start,
                float(d[k]),
                float(t[k]),
                float(t[after[0]]) if after.size else None,
            )
        )
    return out


def control_effort(wheel_speeds: ArrayLike, sample_time: float) -> float:
    """∫‖u‖² dt (rad²/s) of wheel speeds (N, 4) in rad/s held for ``sample_time`` (s) each."""
    u = np.asarray(wheel_speeds, dtype=float)
    return float(np.sum(u * u) * sample_time)


def spread_stats(values: ArrayLike) -> dict[str, float]:
    """p50, p90, p99, max and mean of per-run values (in their unit, e.g. s); NaN each for no value."""
    x = np.asarray(values, dtype=float).reshape(-1)
    if x.size == 0:
        return {k: float("nan") for k in ("p50", "p90", "p99", "max", "mean")}
    p50, p90, p99 = np.percentile(x, [50, 90, 99])
    return {"p50": float(p50), "p90": float(p90), "p99": float(p99), "max": float(x.max()), "mean": float(x.mean())}


def summarize_runs(
    lateness: ArrayLike,
    delays_at_arrival: ArrayLike,
    mean_abs: ArrayLike,
    std_abs: ArrayLike,
    final_delay: ArrayLike,
    tolerance: float = ON_TIME_TOLERANCE,
) -> dict[str, object]:
    """Statistics across runs.

    Parameters
    ----------
    lateness : (R,)
        Global-mission end − nominal end per run (s).
    delays_at_arrival : (R, M)
        Per run and mission, arrival − nominal end (s); NaN for a mission never reached (late). A run
        whose last mission was never reached is not on time, whatever its ``lateness`` bound.
    mean_abs, std_abs : (R, 3)
        Table-2 statistics per run (m, m, rad).
    final_delay : (R,)
        δ at the end of each run (s).
    tolerance : float
        A mission is on time when it arrives at most this late (s).

    Returns
    -------
    dict
        ``runs``; ``completed`` (fraction finished within the horizon); ``on_time`` (probability the
        global mission is on time) and ``missions_on_time``
        (per mission); ``lateness`` and ``final_delay`` percentiles p50/p90/p99/max and mean (s);
        ``table2`` with the mean and standard deviation across runs of m_i and s_i.
    """
    late = np.asarray(lateness, dtype=float)
    arrival = np.asarray(delays_at_arrival, dtype=float)
    m = np.asarray(mean_abs, dtype=float)
    s = np.asarray(std_abs, dtype=float)
    final = np.asarray(final_delay, dtype=float)
    runs = late.size
    if runs == 0:
        raise ValueError("need at least one run")
    missions = missions_on_time(arrival, tolerance)
    completed = ~np.isnan(arrival[:, -1]) if arrival.ndim == 2 and arrival.shape[1] else np.ones(runs, bool)

    spread = runs > 1
    return {
        "runs": runs,
        "tolerance": tolerance,
        "completed": float(np.mean(completed)),
        "on_time": float(np.mean(on_time(completed, late, tolerance))),
        "missions_on_time": [float(v) for v in missions.mean(axis=0)],
        "lateness": spread_stats(late),
        "final_delay": spread_stats(final),
        "table2": {
            "mean_abs_mean": [float(v) for v in m.mean(axis=0)],
            "mean_abs_std": [float(v) for v in (m.std(axis=0, ddof=1) if spread else np.zeros(3))],
            "std_abs_mean": [float(v) for v in s.mean(axis=0)],
            "std_abs_std": [float(v) for v in (s.std(axis=0, ddof=1) if spread else np.zeros(3))],
        },
    }
