"""Wheel-speed limits in planning, re-planning and control."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum.model.control import FeedbackLinearizingController
from mecanum.model.kinematics import MecanumGeometry, inverse_kinematics, max_path_speed
from mecanum.model.missions import GlobalMission, Mission, plan
from mecanum.model.profiles import MotionLimits
from mecanum.model.reference import nominal_reference
from mecanum.model.sensors import Blockage
from mecanum.reconfig.policies import replan, stop
from mecanum.sim.simulate import simulate

LIM = MotionLimits(0.5, 0.5, 1.8)


def test_diagonal_mission_t_min_uses_the_reduced_speed():
    geom = MecanumGeometry(0.1, 0.25, 0.3, max_wheel_speed=15.0)  # 1.5 m/s along an axis
    gm = GlobalMission((Mission.along((0, 0), math.pi / 4, 40.0, 60.0),))
    pm = plan(gm, LIM, geom).missions[0]
    v = 0.1 * 15.0 / math.sqrt(2.0)  # on the diagonal each wheel needs √2 times the speed
    assert pm.limits.v_max == pytest.approx(v, rel=1e-12)
    assert pm.t_min == pytest.approx(40.0 / v + v / (2 * 0.5) + v / (2 * 0.5), rel=1e-12)
    straight = plan(GlobalMission((Mission.along((0, 0), 0.0, 40.0, 60.0),)), LIM, geom).missions[0]
    assert straight.limits.v_max == pytest.approx(1.5) and straight.t_min < pm.t_min


def test_without_a_wheel_limit_nothing_changes(paper):
    a = plan(paper.global_mission, paper.limits, paper.geometry)
    b = plan(paper.global_mission, paper.limits)
    assert a.missions == b.missions and all(pm.limits == paper.limits for pm in a.missions)


@settings(max_examples=150, deadline=None)
@given(
    direction=st.floats(-math.pi, math.pi),
    heading=st.floats(-math.pi, math.pi),
    turn=st.floats(-math.pi, math.pi) | st.just(0.0),
    distance=st.floats(0.5, 30.0),
    wmax=st.floats(3.0, 40.0),
    slack=st.floats(1.0, 3.0),
)
def test_planned_wheel_speeds_never_exceed_the_limit(direction, heading, turn, distance, wmax, slack):
    geom = MecanumGeometry(0.1, 0.25, 0.3, max_wheel_speed=wmax)
    base = plan(GlobalMission((Mission.along((0, 0), direction, distance, 1e3, final_heading=heading + turn),),
                              initial_heading=heading), LIM, geom).missions[0]
    gm = GlobalMission(
        (Mission.along((0, 0), direction, distance, base.t_min * slack, final_heading=heading + turn),),
        initial_heading=heading,
    )
    nominal = plan(gm, LIM, geom)
    ref = nominal_reference(nominal)
    t = np.linspace(0.0, nominal.end_time, 3001)
    pose, vel = ref.at(t)
    u = inverse_kinematics(geom, pose[:, 2], vel)
    assert np.max(np.abs(u)) <= wmax * (1 + 1e-9)
    # the cap is tight: cruising at it without turning, a wheel runs exactly at the limit
    cap = max_path_speed(geom, direction, gm.path.headings[0], gm.path.headings[1], distance)
    if turn == 0.0 and nominal.missions[0].cruise_speed == pytest.approx(cap, rel=1e-12):
        assert np.max(np.abs(u)) == pytest.approx(wmax, rel=1e-9)


def test_replanned_references_respect_the_wheel_limit():
    geom = MecanumGeometry(0.1, 0.25, 0.3, max_wheel_speed=14.0)
    gm = GlobalMission(
        (
            Mission.along((0, 0), math.pi / 4, 20.0, 35.0),
            Mission.along((20 / math.sqrt(2), 20 / math.sqrt(2)), 0.0, 20.0, 30.0, final_heading=math.pi / 3),
        )
    )
    nominal = plan(gm, LIM, geom)
    progress = replan("catch-up", stop(nominal.progress, 10.0, LIM), 16.0, nominal)
    ref = nominal_reference(nominal).__class__(nominal.path, progress)
    t = np.linspace(0.0, progress.t_end + 1.0, 8001)
    pose, vel = ref.at(t)
    assert np.max(np.abs(inverse_kinematics(geom, pose[:, 2], vel))) <= 14.0 * (1 + 1e-9)
    assert max(abs(v) for v in progress.sample(t)[1]) > nominal.missions[0].cruise_speed  # it did catch up


def test_commands_are_scaled_as_a_whole_and_recorded(paper):
    geom = MecanumGeometry(0.1, 0.25, 0.3, max_wheel_speed=13.0)
    sc = paper.with_changes(geometry=geom, obstacles=(Blockage(20.0, 4.0, "b"),))
    res = simulate(sc)
    assert np.max(np.abs(res.wheel_speeds)) <= 13.0 * (1 + 1e-12)
    assert np.any(res.saturation < 1.0)  # noise makes the loop ask for more now and then
    # scaled as a whole: each saturated command is the unlimited command times the recorded factor
    free = FeedbackLinearizingController(MecanumGeometry(0.1, 0.25, 0.3), sc.controller)
    k = np.nonzero(res.saturation[:-1] < 1.0)[0]
    unlimited = free.command(res.measurement[k], res.reference_pose[k], res.reference_pose[k + 1]).wheel_speeds
    np.testing.assert_allclose(res.wheel_speeds[k], unlimited * res.saturation[k, None], rtol=1e-9, atol=1e-9)
    assert res.lateness < 0.2


def test_planning_headroom_lowers_each_missions_speed_and_leaves_the_controller_room():
    """robot.planning_headroom h: each mission's wheel-speed cap is h × the limit's speed (the
    limit is linear in ω_max); at a tight limit less of the run saturates and the robot tracks."""
    from dataclasses import replace as dc_replace

    from mecanum.model.kinematics import max_path_speed
    from mecanum.model.missions import plan
    from mecanum.scenario.files import load_scenario
    from mecanum.sim.simulate import simulate

    sc = load_scenario("paper-clear")
    runs = {}
    for h in (1.0, 0.6):
        s2 = sc.with_changes(geometry=dc_replace(sc.geometry, max_wheel_speed=9.8, planning_headroom=h))
        nominal = plan(s2.global_mission, s2.limits, s2.geometry)
        path = nominal.path
        for i, pm in enumerate(nominal.missions):
            m = pm.mission
            cap = max_path_speed(s2.geometry, m.direction, path.headings[i], path.headings[i + 1], m.distance)
            assert pm.limits.v_max == pytest.approx(min(s2.limits.v_max, h * cap), rel=1e-12)
        runs[h] = simulate(s2)
    assert runs[0.6].outcome.saturated_fraction < runs[1.0].outcome.saturated_fraction - 0.2
    assert runs[0.6].outcome.tracking.mean_abs[0] < runs[1.0].outcome.tracking.mean_abs[0] / 10
    assert not math.isnan(runs[0.6].outcome.robot_arrival_times[-1])  # the robot itself arrives


def test_planning_headroom_through_the_file_and_the_cli(tmp_path):
    from typer.testing import CliRunner

    from mecanum.cli.app import app
    from mecanum.scenario.files import dump_scenario, load_scenario

    sc = load_scenario("paper-clear")
    text = dump_scenario(sc).replace("[robot]\n", "[robot]\nmax_wheel_speed = 9.8\nplanning_headroom = 0.6\n", 1)
    path = tmp_path / "h.toml"
    path.write_text(text, encoding="utf-8")
    assert load_scenario(path).geometry.planning_headroom == 0.6
    runner = CliRunner()
    assert runner.invoke(app, ["validate", str(path)]).exit_code == 0
    res = runner.invoke(app, ["simulate", str(path), "--no-plots", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    bad = path.read_text(encoding="utf-8").replace("planning_headroom = 0.6", "planning_headroom = 1.5")
    path.write_text(bad, encoding="utf-8")
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code == 2 and "robot.planning_headroom" in res.output
