"""Missions, the nominal plan and the reference: geometry and schedule of the paper's scenario."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mecanum.model.missions import GlobalMission, GlobalPath, Mission, MissionError, plan
from mecanum.model.profiles import MotionLimits, t_min
from mecanum.model.reference import nominal_reference

LIM = MotionLimits(0.5, 0.5, 1.8)


def test_paper_missions_geometry_and_schedule(paper):
    gm = paper.global_mission
    np.testing.assert_allclose([m.distance for m in gm.missions], [40.0, 20.0, 40.0])
    np.testing.assert_allclose(gm.missions[2].goal, (40 + 40 / math.sqrt(2), 20 + 40 / math.sqrt(2)))
    np.testing.assert_allclose(gm.nominal_starts, [0.0, 35.0, 72.0])
    np.testing.assert_allclose(gm.nominal_ends, [35.0, 72.0, 124.0])
    nominal = plan(gm, paper.limits)
    assert nominal.end_time == pytest.approx(124.0)
    for pm in nominal.missions:
        assert pm.feasible and pm.planned_delay == 0.0
        assert pm.t_min == t_min(pm.mission.distance, paper.limits)
        assert pm.planned_start == pm.nominal_start and pm.planned_end == pytest.approx(pm.nominal_end)


def test_reference_passes_through_the_stations_at_the_nominal_times(paper):
    nominal = plan(paper.global_mission, paper.limits)
    ref = nominal_reference(nominal)
    stations = [paper.global_mission.missions[0].start] + [m.goal for m in paper.global_mission.missions]
    times = [0.0, 35.0, 72.0, 124.0]
    pose, vel = ref.at(np.array(times))
    np.testing.assert_allclose(pose[:, :2], stations, atol=1e-9)
    np.testing.assert_allclose(vel, 0.0, atol=1e-12)


def test_reference_velocity_is_the_derivative_of_its_pose(paper):
    ref = nominal_reference(plan(paper.global_mission, paper.limits))
    t = np.linspace(0.3, 123.7, 977)
    h = 1e-5
    numeric = (ref.pose(t + h) - ref.pose(t - h)) / (2 * h)
    _, vel = ref.at(t)
    np.testing.assert_allclose(vel, numeric, atol=1e-5)


def test_reference_speed_respects_the_limits_and_the_projection(paper):
    ref = nominal_reference(plan(paper.global_mission, paper.limits))
    t = np.linspace(0, 124, 12401)
    _, vel = ref.at(t)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    np.testing.assert_allclose(speed, np.abs(ref.speed(t)), atol=1e-12)
    assert speed.max() <= paper.limits.v_max
    # Mission 3 is the 45° diagonal: v_x = v_y there.
    m3 = t > 72.0
    np.testing.assert_allclose(vel[m3, 0], vel[m3, 1], atol=1e-12)


def test_infeasible_mission_is_planned_at_t_min_and_pushes_the_next_one():
    gm = GlobalMission(
        (Mission((0, 0), (40, 0), 20.0), Mission((40, 0), (40, 20), 37.0)),
    )
    nominal = plan(gm, LIM)
    m1, m2 = nominal.missions
    assert not m1.feasible
    assert m1.slack == pytest.approx(20.0 - t_min(40.0, LIM))
    assert m1.planned_end == pytest.approx(t_min(40.0, LIM))
    assert m1.planned_delay == pytest.approx(t_min(40.0, LIM) - 20.0)
    assert m2.nominal_start == 20.0 and m2.planned_start == pytest.approx(m1.planned_end)
    assert m2.feasible and m2.planned_end == pytest.approx(m2.nominal_end)  # made up in mission 2


def test_rotation_is_synchronised_with_progress():
    gm = GlobalMission((Mission((0, 0), (10, 0), 30.0, final_heading=math.pi / 2),), initial_heading=0.0)
    nominal = plan(gm, LIM)
    ref = nominal_reference(nominal)
    t = np.linspace(0, 30, 301)
    s = nominal.progress.sample(t)[0]
    np.testing.assert_allclose(ref.pose(t)[:, 2], (math.pi / 2) * s / 10.0, atol=1e-12)


def test_rotation_takes_the_shorter_way():
    gm = GlobalMission((Mission((0, 0), (1, 0), 10.0, final_heading=-3.0),), initial_heading=3.0)
    assert gm.path.headings[-1] - gm.path.headings[0] == pytest.approx(2 * math.pi - 6.0)


@given(s=st.floats(0.0, 100.0))
def test_projection_inverts_pose_on_the_path(paper, s):
    path = paper.global_mission.path
    assert path.project(path.pose(s)[:2]) == pytest.approx(s, abs=1e-9)


def test_path_vectorised_matches_scalar(paper):
    path: GlobalPath = paper.global_mission.path
    s = np.random.default_rng(0).uniform(0, path.length, size=(7, 3))
    poses = path.pose(s)
    assert poses.shape == (7, 3, 3)
    for i in range(7):
        for j in range(3):
            np.testing.assert_array_equal(poses[i, j], path.pose(float(s[i, j])))


@pytest.mark.parametrize(
    "make,field",
    [
        (lambda: Mission((0, 0), (0, 0), 10.0), "goal"),
        (lambda: Mission((0, 0), (1, 0), 0.0), "duration"),
        (lambda: Mission((0, 0), (1, 0), -3.0), "duration"),
        (lambda: Mission((0, math.nan), (1, 0), 3.0), "start"),
        (lambda: Mission.along((0, 0), 0.0, -1.0, 3.0), "distance"),
        (lambda: GlobalMission(()), "missions"),
        (lambda: GlobalMission((Mission((0, 0), (1, 0), 1.0), Mission((2, 0), (3, 0), 1.0))), r"missions\[1\]\.start"),
    ],
)
def test_bad_missions_name_the_field(make, field):
    with pytest.raises(MissionError, match=field):
        make()
