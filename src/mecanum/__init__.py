"""mecanum — keep 4-mecanum-wheeled mobile robots on time.

Plan time-constrained missions with trapezoidal (or jerk-limited) velocity profiles, track them with
a feedback-linearizing controller under measurement noise, stop for obstacles and re-plan to make
the delay up; simulate one run, batches, Monte Carlo studies, sweeps and fleets that share zones;
drive a real robot with the live executor (:class:`MissionExecutor`) and talk ROS 2
(:mod:`mecanum.ros2`, rosbag2 export). The packages follow the blocks of Mellah et al.'s Fig. 3
(``docs/architecture.md``): ``kernel`` (compiled numerics), ``model``, ``reconfig``, ``scenario``,
``sim``, ``fleet``, ``executor``, ``sweep``, ``report``, ``ros2``, ``cli``.

The names below are imported on first use (PEP 562), so ``import mecanum`` is cheap: numba,
pydantic, matplotlib, dask and cyclonedds load only with the names that need them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Public name → the module (under ``mecanum.``) that defines it.
_EXPORTS: dict[str, str] = {
    "BatchResult": "sim.results",
    "Blockage": "model.sensors",
    "CircleObstacle": "model.sensors",
    "ControllerParams": "model.control",
    "FeedbackLinearizingController": "model.control",
    "FleetBatchResult": "fleet.results",
    "FleetResult": "fleet.results",
    "FleetScenario": "fleet.scenario",
    "GlobalMission": "model.missions",
    "MecanumGeometry": "model.kinematics",
    "Mission": "model.missions",
    "MissionExecutor": "executor",
    "MotionLimits": "model.profiles",
    "NominalPlan": "model.missions",
    "PiecewiseProfile": "model.profiles",
    "PoseSensor": "model.sensors",
    "Reference": "model.reference",
    "Scenario": "scenario.spec",
    "ScenarioError": "scenario.problems",
    "SimulationResult": "sim.results",
    "Sonar": "model.sensors",
    "cruise_speed": "model.profiles",
    "load_any": "fleet.schema",
    "load_fleet": "fleet.schema",
    "load_scenario": "scenario.files",
    "nominal_reference": "model.reference",
    "plan": "model.missions",
    "rest_to_rest": "model.profiles",
    "simulate": "sim.simulate",
    "simulate_batch": "sim.simulate",
    "simulate_fleet": "fleet.tracking",
    "simulate_fleet_batch": "fleet.tracking",
    "t_min": "model.profiles",
    "time_optimal": "model.profiles",
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from mecanum.executor import MissionExecutor
    from mecanum.fleet.results import FleetBatchResult, FleetResult
    from mecanum.fleet.scenario import FleetScenario
    from mecanum.fleet.schema import load_any, load_fleet
    from mecanum.fleet.tracking import simulate_fleet, simulate_fleet_batch
    from mecanum.model.control import ControllerParams, FeedbackLinearizingController
    from mecanum.model.kinematics import MecanumGeometry
    from mecanum.model.missions import GlobalMission, Mission, NominalPlan, plan
    from mecanum.model.profiles import MotionLimits, PiecewiseProfile, cruise_speed, rest_to_rest, t_min, time_optimal
    from mecanum.model.reference import Reference, nominal_reference
    from mecanum.model.sensors import Blockage, CircleObstacle, PoseSensor, Sonar
    from mecanum.scenario.files import load_scenario
    from mecanum.scenario.problems import ScenarioError
    from mecanum.scenario.spec import Scenario
    from mecanum.sim.results import BatchResult, SimulationResult
    from mecanum.sim.simulate import simulate, simulate_batch


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"mecanum.{module}"), name)
    globals()[name] = value  # later look-ups skip this hook
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
