"""Tracking statistics (the paper's Table 2).

For each axis i (x, y, θ) the error is ``e_i(k) = y_ref,i(k) − x_i(k)``; angle errors are wrapped
to (−π, π]. ``m_i`` is the mean of ``|e_i|`` and ``s_i`` the sample standard deviation of ``|e_i|``
(the paper's formula lacks its square root, see ``docs/assumptions.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .kinematics import wrap_angle

__all__ = ["TrackingStatistics", "PAPER_TABLE2", "tracking_errors", "tracking_statistics"]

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
    e = np.abs(tracking_errors(reference, actual))
    if e.ndim != 2 or e.shape[0] < 2:
        raise ValueError(f"need at least two samples of shape (N, 3), got {e.shape}")
    return TrackingStatistics(
        mean_abs=tuple(float(v) for v in e.mean(axis=0)),
        std_abs=tuple(float(v) for v in e.std(axis=0, ddof=1)),
        max_abs=tuple(float(v) for v in e.max(axis=0)),
        samples=int(e.shape[0]),
    )
