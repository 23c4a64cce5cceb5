"""mecanum — keep 4-mecanum-wheeled mobile robots on time.

Plan time-constrained missions with trapezoidal velocity profiles, track them with a
feedback-linearizing controller under measurement noise, and (in later releases) re-plan around
obstacles. The modules follow the blocks of Mellah et al.'s Fig. 3; see ``docs/architecture.md``.
"""

from .control import ControllerParams, FeedbackLinearizingController
from .kinematics import MecanumGeometry
from .missions import GlobalMission, Mission, NominalPlan, plan
from .profiles import MotionLimits, PiecewiseProfile, cruise_speed, rest_to_rest, t_min, time_optimal
from .reference import Reference, nominal_reference
from .scenario import Scenario, ScenarioError, load_scenario
from .sensors import Blockage, CircleObstacle, PoseSensor, Sonar
from .simulation import SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
    "Blockage",
    "CircleObstacle",
    "ControllerParams",
    "FeedbackLinearizingController",
    "GlobalMission",
    "MecanumGeometry",
    "Mission",
    "MotionLimits",
    "NominalPlan",
    "PiecewiseProfile",
    "PoseSensor",
    "Reference",
    "Scenario",
    "ScenarioError",
    "SimulationResult",
    "Sonar",
    "cruise_speed",
    "load_scenario",
    "nominal_reference",
    "plan",
    "rest_to_rest",
    "simulate",
    "t_min",
    "time_optimal",
]
