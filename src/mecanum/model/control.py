"""Feedback-linearizing tracking control with pole placement (the *controller* block of Fig. 3).

The paper's eq. (5) with n = 1: ``v = K (Y_ref − Y) + Ẏ_ref``, ``u = B(Y_θ)⁺ v``, with
``K = diag(−p_x, −p_y, −p_θ)`` from real poles p < 0 (rad/s). The controller runs at sample time Ts
with a zero-order hold on the wheel speeds, so two choices make it exact in discrete time:

* the feed-forward is the reference's displacement over the coming sample divided by Ts,
  ``(Y_ref(t + Ts) − Y_ref(t)) / Ts``, not its velocity at the sample start;
* with ``discretization="exact"`` (the default) the wheel speeds are those whose constant body twist
  moves the measured pose to ``Y + v Ts`` in one sample (SE(2) logarithm, see
  in the compiled law); ``"paper"`` uses ``B(Y_θ)⁺ v`` as printed. The two agree
  whenever the commanded rotation over the sample is zero, and to first order in θ̇ Ts otherwise.

The sampled error then obeys ``e_{k+1} = (1 + p Ts) e_k`` on each axis, stable only for
``−2/Ts < p < 0``: other poles are rejected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum.model.kinematics import MecanumGeometry

if TYPE_CHECKING:  # numba is loaded on first use, not on import
    from mecanum.kernel.loop import ControlLaw

__all__ = ["ControllerError", "ControllerParams", "Command", "FeedbackLinearizingController", "pole_problem"]

Array = NDArray[np.float64]
Discretization = Literal["exact", "paper"]


class ControllerError(ValueError):
    """Invalid controller parameters."""


def pole_problem(pole: float, sample_time: float) -> str | None:
    """Why a pole (rad/s, < 0) is unstable at ``sample_time`` (s) — the sampled error
    ``e_{k+1} = (1 + p Ts) e_k`` grows unless ``|1 + p Ts| < 1`` — or None: the one stability check."""
    if abs(1.0 + pole * sample_time) < 1.0:
        return None
    return (f"{pole:g} rad/s is unstable with sample_time {sample_time:g} s "
            f"(|1 + p Ts| = {abs(1.0 + pole * sample_time):.3g} >= 1; need p > {-2.0 / sample_time:g})")

@dataclass(frozen=True, slots=True)
class ControllerParams:
    """Parameters of the tracking controller.

    Parameters
    ----------
    poles : tuple of 3 float
        Closed-loop poles (p_x, p_y, p_θ) in rad/s, each in (−2/Ts, 0).
    sample_time : float
        Controller period Ts (s), > 0.
    discretization : {"exact", "paper"}
        How the velocity command becomes wheel speeds (see the module notes).
    """

    poles: tuple[float, float, float]
    sample_time: float
    discretization: Discretization = "exact"

    def __post_init__(self) -> None:
        ts = self.sample_time
        if not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
            raise ControllerError(f"sample_time: must be a finite number > 0, got {ts!r}")
        poles = tuple(float(p) for p in self.poles)
        if len(poles) != 3:
            raise ControllerError(f"poles: need three poles (x, y, θ), got {len(poles)}")
        for axis, p in zip(("x", "y", "theta"), poles):
            if not math.isfinite(p) or p >= 0:
                raise ControllerError(f"poles.{axis}: must be a finite number < 0 (rad/s), got {p!r}")
            if (problem := pole_problem(p, ts)) is not None:
                raise ControllerError(f"poles.{axis}: {problem}")
        object.__setattr__(self, "poles", poles)
        if self.discretization not in ("exact", "paper"):
            raise ControllerError(
                f"discretization: must be 'exact' or 'paper', got {self.discretization!r}"
            )

    @property
    def gains(self) -> Array:
        """Diagonal of K = diag(−p) (1/s), shape (3,)."""
        return -np.asarray(self.poles, dtype=float)


@dataclass(frozen=True, slots=True)
class Command:
    """One control step's output (leading batch dimensions ``...``).

    A pose whose inputs are not all finite (NaN or ±inf in the measurement or the reference — a
    sensor dropout, an uninitialised reference) gets no command: zero wheel speeds, zero velocity,
    saturation 0 and ``valid`` False, so a live loop stops the wheels instead of sending NaN
    (ros2_control's convention of a flagged, safe command). The same holds for a command that
    overflows (inputs far outside the agreed ranges).

    Attributes
    ----------
    wheel_speeds : ndarray, shape (..., 4)
        Wheel speeds to hold over the sample (rad/s), after the wheel-speed limit; 0 where not ``valid``.
    velocity : ndarray, shape (..., 3)
        World velocity command v of eq. (5) (m/s, m/s, rad/s), before the limit; 0 where not ``valid``.
    saturation : ndarray, shape (...)
        Factor in (0, 1] applied to the whole twist by the wheel-speed limit (1: not saturated); 0
        where not ``valid`` (the twist is cut to nothing).
    valid : ndarray of bool, shape (...)
        Whether the command was computed from finite inputs (and is finite).
    fault : str
        ``""`` when every pose is valid; else what was wrong (which inputs, how many poses).
    """

    wheel_speeds: Array
    velocity: Array
    saturation: Array
    valid: NDArray[np.bool_] = field(default_factory=lambda: np.array(True))
    fault: str = ""


_ZERO_WHEELS = (0.0, 0.0, 0.0, 0.0)


def _bad_inputs(**poses: Array) -> str:
    """Names of the inputs with a non-finite value (``measured``, ``ref_now``, ``ref_next``)."""
    return ", ".join(name for name, a in poses.items() if not np.all(np.isfinite(a)))


@dataclass(frozen=True, slots=True)
class FeedbackLinearizingController:
    """The paper's controller for one geometry and one parameter set.

    The law itself is compiled once, in :func:`mecanum.kernel.loop.control_law` (the closed loop of the
    simulator runs the same function); :attr:`law` holds its typed constants.
    """

    geometry: MecanumGeometry
    params: ControllerParams
    law: ControlLaw = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        from mecanum.kernel.loop import ControlLaw

        p, g = self.params, self.geometry
        k = p.gains
        wmax = math.inf if g.max_wheel_speed is None else float(g.max_wheel_speed)
        ts, rw = float(p.sample_time), float(g.wheel_radius)
        law = ControlLaw(float(k[0]), float(k[1]), float(k[2]), ts, p.discretization == "exact",
                         wmax, float(g.l), rw, 1.0 / ts, 1.0 / rw)
        object.__setattr__(self, "law", law)

    def command(self, measured: ArrayLike, ref_now: ArrayLike, ref_next: ArrayLike) -> Command:
        """Wheel speeds for one sample, for one pose or a batch (leading dimensions ``...``).

        ``measured`` is Y, ``ref_now`` and ``ref_next`` the reference poses at t and t + Ts
        (m, m, rad), each of shape (..., 3) (broadcast). The velocity command is
        ``v = K (Y_ref − Y) + (Y_ref(t+Ts) − Y_ref(t)) / Ts`` (angle differences wrapped).
        """
        from mecanum.kernel.loop import control_law, control_many

        y, r0, r1 = np.asarray(measured, dtype=float), np.asarray(ref_now, dtype=float), np.asarray(ref_next, dtype=float)
        if y.shape == r0.shape == r1.shape == (3,):  # one pose: the compiled law, without reshaping
            yx, yy, yt = y.tolist()
            ax, ay, at = r0.tolist()
            bx, by, bt = r1.tolist()
            s = yx + yy + yt + ax + ay + at + bx + by + bt
            if s - s == 0.0:  # all finite (a NaN or ±inf makes the sum NaN or ±inf)
                out = control_law(self.law, yx, yy, yt, ax, ay, at, bx, by, bt, 1.0)
                w = out[0] + out[1] + out[2] + out[3] + out[5] + out[6] + out[7]
                if w - w == 0.0:
                    return Command(np.array(out[:4]), np.array(out[5:]), np.array(out[4]), np.array(True))
                fault = "non-finite command (overflow)"
            else:
                fault = f"non-finite input: {_bad_inputs(measured=y, ref_now=r0, ref_next=r1) or 'overflow'}"
            return Command(np.zeros(4), np.zeros(3), np.array(0.0), np.array(False), fault)
        y, r0, r1 = np.broadcast_arrays(y, r0, r1)
        if y.shape[-1:] != (3,):
            raise ValueError(f"measured, ref_now, ref_next: need poses of shape (..., 3), got {y.shape}")
        lead = y.shape[:-1]
        out = np.empty((int(np.prod(lead, dtype=int)), 8))
        control_many(
            self.law, np.ascontiguousarray(y.reshape(-1, 3)), np.ascontiguousarray(r0.reshape(-1, 3)),
            np.ascontiguousarray(r1.reshape(-1, 3)), out,
        )
        fault = ""
        if np.isfinite(out).all() and np.isfinite(y).all() and np.isfinite(r0).all() and np.isfinite(r1).all():
            valid = np.ones(out.shape[0], dtype=bool)
        else:
            finite_in = np.isfinite(y).all(axis=-1) & np.isfinite(r0).all(axis=-1) & np.isfinite(r1).all(axis=-1)
            valid = finite_in.reshape(-1) & np.isfinite(out).all(axis=-1)
            out[~valid] = 0.0
            n_bad_in = int(np.count_nonzero(~finite_in))
            parts = []
            if n_bad_in:
                parts.append(f"non-finite input ({_bad_inputs(measured=y, ref_now=r0, ref_next=r1)}) in {n_bad_in} of {valid.size} poses")
            n_over = int(np.count_nonzero(~valid)) - n_bad_in
            if n_over:
                parts.append(f"non-finite command (overflow) in {n_over} of {valid.size} poses")
            fault = "; ".join(parts)
        out = out.reshape(lead + (8,))
        return Command(out[..., :4].copy(), out[..., 5:].copy(), out[..., 4].copy(), valid.reshape(lead), fault)
