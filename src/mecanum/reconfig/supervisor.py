"""The supervisor of the reconfiguration block (the paper's Fig. 3): stop the reference when the
way is blocked, re-plan it with the policy when it is clear again.

:class:`Supervisor` is the one the simulator's lanes and the live executor (:mod:`mecanum.executor`)
both run. A lane accepts any :class:`Lookout` in its place — the fleet's tracking pass replays the
references its deciding pass chose (:class:`mecanum.fleet.tracking.Replay`).

Times in s, progress in m along the path.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from numpy.typing import ArrayLike

from mecanum.model.missions import NominalPlan
from mecanum.model.profiles import MotionLimits, PiecewiseProfile
from mecanum.model.sensors import ObstacleMonitor
from mecanum.reconfig.policies import Policy, compiled, replan, replan_arrays, stop

__all__ = ["KEEP", "STOP", "REPLAN", "LookEvent", "Lookout", "Supervisor"]

#: What a look does with the reference (:meth:`Supervisor.decide`): keep it, stop it, re-plan it.
KEEP, STOP, REPLAN = 0, 1, 2

#: One event of a look: (sample index, "blocked" | "clear", the names blocking).
LookEvent = tuple[int, str, tuple[str, ...]]


class Lookout(Protocol):
    """What a simulator lane asks of whoever acts on the way ahead.

    ``progress``: the reference's progress profile now (m along the path); ``events``: the looks so
    far that changed something (:data:`LookEvent`); ``transitions``: sample indices, besides the
    lane's own blockages' starts and ends, at which :meth:`look` may change the reference (the lane
    looks at least there)."""

    progress: PiecewiseProfile
    events: list[LookEvent]
    transitions: Sequence[int]

    def look(self, k: int, t: float, probe: ArrayLike, reported: Sequence[str] = ()) -> bool:
        """Act at sample ``k`` (time ``t``, s) seen from ``probe`` (m); whether the reference changed."""
        ...


class Supervisor:
    """Acts on the way ahead (the reconfiguration block of Fig. 3): stops the reference when the way
    is blocked, re-plans it with the policy when it is clear again.

    Holds the reference's current progress profile ``progress`` (m along the path), whether it is
    ``stopped``, the obstacles blocking now (``active``) and the ``events`` so far, each
    ``(sample index, "blocked" | "clear", names)``. The simulator's lanes and the live executor are
    both built on it; it is a :class:`Lookout` whose only ``transitions`` are its monitor's. ``arrays``: :func:`~mecanum.reconfig.policies.replan_arrays` of ``nominal``, when the
    caller has them (many supervisors of one plan).
    """

    def __init__(self, nominal: NominalPlan, monitor: ObstacleMonitor, policy: Policy, limits: MotionLimits,
                 arrays=None) -> None:  # type: ignore[no-untyped-def]
        self.nominal = nominal
        self.monitor = monitor
        self.policy: Policy = policy
        self.limits = limits  # the robot's (each mission re-plans within its own)
        self.progress: PiecewiseProfile = nominal.progress
        self.arrays = arrays  # the plan as the compiled re-planning reads it (replan_arrays), else built at the first re-plan
        self.stopped = False
        self.active: set[str] = set()
        self.events: list[tuple[int, str, tuple[str, ...]]] = []
        self.transitions: tuple[int, ...] = ()  # beyond the monitor's blockages, none

    def look(self, k: int, t: float, probe: ArrayLike, reported: Sequence[str] = ()) -> bool:
        """Act on the way ahead at sample ``k`` (time ``t``, s), seen from ``probe`` (the position
        the sonar sees from, m), with the obstacles ``reported`` by the caller; returns whether the
        reference changed. Raises :class:`~mecanum.model.profiles.ProfileError` when a re-plan is
        impossible within the limits."""
        s_ref = self.progress.state(t)[0]
        names = self.monitor.blocking(t, probe, s_ref)
        if reported:
            names = names + tuple(n for n in reported if n not in names)
        action = self.decide(names)
        if action == STOP:
            self.progress = stop(self.progress, t, self.limits)
        elif action == REPLAN:
            self.progress = replan(self.policy, self.progress, t, self.nominal, arrays=self.compiled_plan())  # each mission's own limits
        self.commit(k, names, action)  # after the re-plan: one that fails is tried again at the next look
        return action != KEEP

    def compiled_plan(self):  # type: ignore[no-untyped-def]
        """The plan as the compiled re-planning reads it (:func:`~mecanum.reconfig.policies.replan_arrays`),
        built at the first need; None when this reference is not re-planned compiled."""
        if self.arrays is None and compiled(self.progress, self.nominal):
            self.arrays = replan_arrays(self.nominal)
        return self.arrays

    def decide(self, names: tuple[str, ...]) -> int:
        """What to do with the reference when ``names`` block the way: :data:`STOP` (it moves and
        the way is blocked), :data:`REPLAN` (it is stopped and the way is clear) or :data:`KEEP`."""
        if names and not self.stopped:
            return STOP
        if not names and self.stopped:
            return REPLAN
        return KEEP

    def commit(self, k: int, names: tuple[str, ...], action: int) -> None:
        """Record the look at sample ``k`` that saw ``names`` and took ``action``: the state and
        the event ("blocked" when the way becomes blocked or new obstacles block it, "clear")."""
        if action == STOP:
            self.stopped = True
            self.events.append((k, "blocked", names))
        elif action == REPLAN:
            self.stopped = False
            self.events.append((k, "clear", names))
        elif names and not set(names) <= self.active:
            self.events.append((k, "blocked", names))
        self.active = set(names)
