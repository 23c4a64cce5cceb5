"""Closed-loop simulation (the whole of Fig. 3): the simulator owns time.

Each sample k (t_k = t0 + k Ts): measure ``Y_k = X_k + e_k`` (``e_k ~ N(0, W)`` from the run's seeded
generator), compute the wheel speeds with the controller from ``Y_k`` and the reference at t_k and
t_{k+1}, hold them over the sample, and move the true state exactly (constant body twist, closed-form
SE(2) exponential). The tracking loop is written over a leading batch axis of runs so that batch
simulation shares it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .control import FeedbackLinearizingController
from .kinematics import body_jacobian, se2_exp_step, wrap_angle
from .metrics import TrackingStatistics, tracking_errors, tracking_statistics
from .missions import NominalPlan, plan
from .reference import Reference, nominal_reference
from .scenario import Scenario

__all__ = ["SimulationResult", "simulate", "track"]

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class SimulationResult:
    """What a closed-loop run produced; every array has one row per sample k = 0..N.

    Attributes
    ----------
    scenario : Scenario
    plan : NominalPlan
    reference : Reference
        The reference tracked.
    time : ndarray, shape (N+1,)
        Sample times (s).
    progress : ndarray, shape (N+1,)
        Reference progress s along the global path (m).
    reference_pose, reference_velocity : ndarray, shape (N+1, 3)
        Y_ref (m, m, rad; θ unwrapped) and Ẏ_ref (m/s, m/s, rad/s).
    state : ndarray, shape (N+1, 3)
        True pose X (m, m, rad; θ wrapped).
    measurement : ndarray, shape (N+1, 3)
        Measured pose Y = X + e.
    wheel_speeds : ndarray, shape (N+1, 4)
        Wheel speeds held from t_k to t_{k+1} (rad/s), order FL, FR, RL, RR.
    saturation : ndarray, shape (N+1,)
        Wheel-limit scaling applied to the command (1: none).
    """

    scenario: Scenario
    plan: NominalPlan
    reference: Reference
    time: Array
    progress: Array
    reference_pose: Array
    reference_velocity: Array
    state: Array
    measurement: Array
    wheel_speeds: Array
    saturation: Array

    def errors(self, against: str = "state") -> Array:
        """Tracking error ``Y_ref − X`` (``against="state"``) or ``Y_ref − Y`` (``"measurement"``), (N+1, 3)."""
        return tracking_errors(self.reference_pose, self._actual(against))

    def tracking_statistics(self, against: str = "state") -> TrackingStatistics:
        """Table-2 statistics of the run against the true state or the measurement."""
        return tracking_statistics(self.reference_pose, self._actual(against))

    def _actual(self, against: str) -> Array:
        if against == "state":
            return self.state
        if against == "measurement":
            return self.measurement
        raise ValueError(f"against: must be 'state' or 'measurement', got {against!r}")

    def arrival_times(self) -> list[float | None]:
        """Per mission, the first sample time (s) at which the reference has reached its goal, or None."""
        out: list[float | None] = []
        for pm in self.plan.missions:
            reached = np.nonzero(self.progress >= pm.s_end - 1e-9)[0]
            out.append(float(self.time[reached[0]]) if reached.size else None)
        return out

    @property
    def completed(self) -> bool:
        """Whether the reference reached the last goal within the horizon."""
        return self.arrival_times()[-1] is not None


def track(
    controller: FeedbackLinearizingController,
    reference_poses: Array,
    initial_state: Array,
    noise: Array,
) -> tuple[Array, Array, Array, Array]:
    """Run the tracking loop for R runs at once.

    Parameters
    ----------
    controller : FeedbackLinearizingController
    reference_poses : ndarray, shape (N+2, 3)
        Y_ref at t_0 … t_{N+1} (m, m, rad), shared by all runs.
    initial_state : ndarray, shape (R, 3)
        X at t_0.
    noise : ndarray, shape (R, N+1, 3)
        Measurement noise e_k.

    Returns
    -------
    state, measurement : ndarray, shape (R, N+1, 3)
    wheel_speeds : ndarray, shape (R, N+1, 4)
    saturation : ndarray, shape (R, N+1)
    """
    runs, samples = noise.shape[0], noise.shape[1]
    ts = controller.params.sample_time
    jt = body_jacobian(controller.geometry).T
    state = np.empty((runs, samples, 3))
    meas = np.empty((runs, samples, 3))
    wheels = np.empty((runs, samples, 4))
    sat = np.empty((runs, samples))
    x = np.array(initial_state, dtype=float)
    for k in range(samples):
        y = x + noise[:, k]
        cmd = controller.command(y, reference_poses[k], reference_poses[k + 1])
        state[:, k] = x
        meas[:, k] = y
        wheels[:, k] = cmd.wheel_speeds
        sat[:, k] = cmd.saturation
        x = se2_exp_step(x, cmd.wheel_speeds @ jt, ts)
    return state, meas, wheels, sat


def simulate(scenario: Scenario, *, seed: int | None = None) -> SimulationResult:
    """Simulate the scenario's global mission tracking its nominal reference.

    Parameters
    ----------
    scenario : Scenario
    seed : int, optional
        Overrides ``scenario.seed`` for the measurement noise.

    Returns
    -------
    SimulationResult
        Samples every ``Ts`` from the global mission's start over the horizon (``scenario.horizon``,
        by default until the plan ends).
    """
    nominal = plan(scenario.global_mission, scenario.limits)
    reference = nominal_reference(nominal)
    ts = scenario.controller.sample_time
    t0 = scenario.global_mission.start_time
    horizon = scenario.horizon if scenario.horizon is not None else nominal.end_time - t0
    n = max(int(math.ceil(horizon / ts - 1e-9)), 1)
    time = t0 + ts * np.arange(n + 2)
    progress, speed, _ = reference.progress.sample(time)
    ref_pose = reference.path.pose(progress)
    ref_vel = reference.path.tangent(progress) * speed[:, None]
    rng = np.random.default_rng(scenario.seed if seed is None else seed)
    noise = scenario.sensor.draw(rng, n + 1)
    controller = FeedbackLinearizingController(scenario.geometry, scenario.controller)
    x0 = ref_pose[:1].copy()
    x0[:, 2] = wrap_angle(x0[:, 2])
    state, meas, wheels, sat = track(controller, ref_pose, x0, noise[None])
    return SimulationResult(
        scenario=scenario,
        plan=nominal,
        reference=reference,
        time=time[:-1],
        progress=progress[:-1],
        reference_pose=ref_pose[:-1],
        reference_velocity=ref_vel[:-1],
        state=state[0],
        measurement=meas[0],
        wheel_speeds=wheels[0],
        saturation=sat[0],
    )
