"""mecanum — keep 4-mecanum-wheeled mobile robots on time.

Plan time-constrained missions with trapezoidal (or jerk-limited) velocity profiles, track them with
a feedback-linearizing controller under measurement noise, stop for obstacles and re-plan to make
the delay up; simulate one run, batches, Monte Carlo studies and sweeps; drive a real robot with the
live executor (``mecanum.executor``) and talk ROS 2 (``mecanum.ros2``, rosbag2 export). The modules
follow the blocks of Mellah et al.'s Fig. 3; see ``docs/architecture.md``.

The names below are imported on first use (PEP 562), so ``import mecanum`` is cheap and the command
line pays for numba, pydantic and matplotlib only in the commands that need them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Public name → the submodule that defines it.
_EXPORTS: dict[str, str] = {
    "Blockage": "sensors",
    "CircleObstacle": "sensors",
    "ControllerParams": "control",
    "FeedbackLinearizingController": "control",
    "GlobalMission": "missions",
    "MecanumGeometry": "kinematics",
    "Mission": "missions",
    "MotionLimits": "profiles",
    "NominalPlan": "missions",
    "PiecewiseProfile": "profiles",
    "PoseSensor": "sensors",
    "Reference": "reference",
    "Scenario": "scenario",
    "ScenarioError": "scenario",
    "SimulationResult": "simulation",
    "Sonar": "sensors",
    "cruise_speed": "profiles",
    "load_scenario": "scenario",
    "nominal_reference": "reference",
    "plan": "missions",
    "rest_to_rest": "profiles",
    "simulate": "simulation",
    "t_min": "profiles",
    "time_optimal": "profiles",
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from .control import ControllerParams, FeedbackLinearizingController
    from .kinematics import MecanumGeometry
    from .missions import GlobalMission, Mission, NominalPlan, plan
    from .profiles import MotionLimits, PiecewiseProfile, cruise_speed, rest_to_rest, t_min, time_optimal
    from .reference import Reference, nominal_reference
    from .scenario import Scenario, ScenarioError, load_scenario
    from .sensors import Blockage, CircleObstacle, PoseSensor, Sonar
    from .simulation import SimulationResult, simulate


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later look-ups skip this hook
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
