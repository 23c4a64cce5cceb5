"""The reference trajectory actually tracked (the *reference trajectory* block of Fig. 3).

A :class:`Reference` is a progress profile s(t) (m) along a :class:`~mecanum.model.missions.GlobalPath`,
projected on x, y and θ: ``Y_ref(t) = path.pose(s(t))``, ``Ẏ_ref(t) = path.tangent(s(t)) ṡ(t)``.
The nominal reference follows the nominal plan; reconfiguration replaces the progress profile from
some time on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum.model.missions import GlobalPath, NominalPlan
from mecanum.model.profiles import PiecewiseProfile

__all__ = ["Reference", "nominal_reference"]

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Reference:
    """A reference trajectory.

    Parameters
    ----------
    path : GlobalPath
        Geometry followed.
    progress : PiecewiseProfile
        Progress s(t) along the path (m), as a function of time (s).
    """

    path: GlobalPath
    progress: PiecewiseProfile

    def pose(self, t: ArrayLike) -> Array:
        """Reference pose (m, m, rad) at times ``t`` (s), shape ``t.shape + (3,)``; θ unwrapped."""
        s, _, _ = self.progress.sample(t)
        return self.path.pose(s)

    def at(self, t: ArrayLike) -> tuple[Array, Array]:
        """Reference pose (m, m, rad) and velocity (m/s, m/s, rad/s) at times ``t`` (s).

        Both have shape ``t.shape + (3,)``.
        """
        s, v, _ = self.progress.sample(t)
        return self.path.pose(s), self.path.tangent(s) * v[..., None]

    def speed(self, t: ArrayLike) -> Array:
        """Path speed ṡ (m/s) at times ``t`` (s)."""
        return self.progress.sample(t)[1]


def nominal_reference(nominal: NominalPlan) -> Reference:
    """The reference of the nominal plan (no obstacle, no delay)."""
    return Reference(nominal.path, nominal.progress)
