"""A fleet live over DDS (issue 24): ``mecanum ros2 fleet`` (the coordinator and one live executor
per robot) against ``mecanum ros2 sim --fleet`` (the robots; one process for all, or one per robot
with ``--robot``), on loopback: arrivals, waits and swaps equal ``simulate_fleet``'s within one
sample; a robot gone silent is lost — the robot waiting for it is held at its gate, short of the
zone, and the command exits 1 naming it."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import textwrap

import pytest
from fleetgen import grid
from test_fleet_reorder import _crossing
from test_ros2 import LISTENER_BASE, _kill, _mecanum, dds_env  # noqa: F401 - the loopback DDS fixture

pytest.importorskip("cyclonedds")

from mecanum.fleet.schema import dump_fleet, load_fleet, parse_fleet  # noqa: E402
from mecanum.fleet.tracking import simulate_fleet  # noqa: E402


# The listener's own definition of mecanum_msgs/FleetEvent (not mecanum's): decodes what ros2 fleet says.
EVENTS = LISTENER_BASE + textwrap.dedent('''
    @dataclass
    class Ev(IdlStruct, typename="mecanum_msgs::msg::dds_::FleetEvent_"):
        stamp: Stamp
        kind: str
        robot: str
        event: str
        others: sequence[str]
        value: float64

    dp = DomainParticipant(int(sys.argv[1]))
    rd = DataReader(dp, Topic(dp, "rt/fleet/events", Ev), qos=Qos(Policy.Reliability.Reliable(0), Policy.History.KeepAll))
    print("ready", flush=True)
    end, last = time.monotonic() + float(sys.argv[2]), None
    while time.monotonic() < end:
        for e in rd.take(N=100):
            if e is not None and hasattr(e, "kind"):
                t = e.stamp.sec + e.stamp.nanosec * 1e-9
                print(f"{e.kind}|{e.robot}|{e.event}|{','.join(e.others)}|{e.value!r}|{t:.2f}", flush=True)
                last = time.monotonic()
        if last is not None and time.monotonic() - last > 4.0:
            break
        time.sleep(0.01)
''')


def _events(env, domain):
    p = subprocess.Popen([sys.executable, "-c", EVENTS, str(domain), "300"], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    return p


def _arrivals(text: str) -> dict[str, list[float | None]]:
    out = {}
    for m in re.finditer(r"^(\S+): \d+ samples, arrivals (.*?) s", text, re.M):
        out[m.group(1)] = [None if a == "—" else float(a) for a in m.group(2).split(", ")]
    return out


def _run(env, fleet_file: str, sims: list[list[str]], *fleet_args: str, timeout: float = 600):
    procs = [subprocess.Popen(_mecanum("ros2", "sim", "--fleet", fleet_file, "--idle", "3", "--wait", "120", *extra),
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for extra in sims]
    try:
        fl = subprocess.run(_mecanum("ros2", "fleet", fleet_file, *fleet_args), env=env, capture_output=True, text=True,
                            timeout=timeout)
        outs = [p.communicate(timeout=120)[0] for p in procs]
    finally:
        _kill(procs)
    return fl, outs


def _check_equal(fleet, fl, policy=None):
    res = simulate_fleet(fleet, policy=policy)
    ts = fleet.sample_time
    got = _arrivals(fl.stdout)
    for name, run in zip(res.names, res.runs):
        want = run.arrival_times()
        assert len(got[name]) == len(want)
        assert all(g is not None and abs(g - w) <= ts + 1e-9 for g, w in zip(got[name], want)), (name, got[name], want)
    waits = re.findall(r"^wait: (\S+) at (.+?) for (.+?) from ([\d.]+) to ([\d.]+|never) s", fl.stdout, re.M)
    assert [(w[0], w[1]) for w in waits] == [(w.robot, w.gate) for w in res.waits]
    for w, (_, _, _, since, until) in zip(res.waits, waits):
        assert abs(float(since) - w.since) <= ts + 1e-9 and abs(float(until) - w.until) <= ts + 1e-9
    swaps = re.findall(r"^swap: t = ([\d.]+) s, (.+?): (\S+) before (\S+)$", fl.stdout, re.M)
    assert [(s[1], s[2], s[3]) for s in swaps] == [(s.zone, s.first, s.then) for s in res.swaps]
    return res


def test_fleet_handoff_over_dds_is_simulate_fleet(dds_env):
    env, _ = dds_env
    fl, outs = _run(env, "fleet-handoff", [[]])
    assert fl.returncode == 0, fl.stderr[-2000:]
    assert "ros2 fleet: done" in fl.stdout
    res = _check_equal(load_fleet("fleet-handoff"), fl)
    assert res.waits  # B waits for A's hand-off, over DDS too


def test_four_robots_crossing_a_process_each_with_reorder(dds_env, tmp_path):
    env, _ = dds_env
    doc = grid(2, 2, legs=1, spacing=3.0, seed=4, start_spread=6.0, blockages=1, policy="reorder")
    fleet = parse_fleet(doc)
    path = tmp_path / "crossing4.toml"
    path.write_text(dump_fleet(fleet), encoding="utf-8")
    fl, outs = _run(env, str(path), [["--robot", name] for name in fleet.names])
    assert fl.returncode == 0, fl.stderr[-2000:]
    _check_equal(fleet, fl)


def test_a_robot_lost_mid_run_holds_the_one_waiting_for_it(dds_env, tmp_path):
    env, _ = dds_env
    fleet = _crossing(12.0).with_changes(policy="independent")
    path = tmp_path / "crossing.toml"
    path.write_text(dump_fleet(fleet), encoding="utf-8")
    # A's robot falls silent at 8 s (its process stops answering), before the crossing it is due at first
    listener = _events(env, dds_env[1])
    try:
        # B's sim must outlast the fleet's --wait for A without a command (lock-step: A's sample is due first)
        fl, outs = _run(env, str(path), [["--robot", "A", "--duration", "8"], ["--robot", "B", "--idle", "10"]],
                        "--wait", "3")
        heard, _ = listener.communicate(timeout=60)
    finally:
        _kill([listener])
    events = [line.split("|") for line in heard.splitlines() if line.count("|") == 5]
    assert ["held", "B", "zone 0 enter (B)", "A"] in [e[:4] for e in events]
    assert ["lost", "A", "lost", ""] in [e[:4] for e in events]  # no one was held by A yet when it was lost
    assert [e[0] for e in events].index("lost") < [e[:2] for e in events].index(["held", "B"])
    assert fl.returncode == 1, fl.stdout
    assert re.search(r"lost A at 8\.0\d s; held at their gates by them: B", fl.stderr), fl.stderr
    assert re.search(r"^A: \d+ samples, arrivals — s, LOST at 8\.0\d s", fl.stdout, re.M)
    assert re.search(r"^wait: B at zone 0 enter \(B\) for A from [\d.]+ to never s", fl.stdout, re.M)
    # B stopped short of the crossing (20, 0): its footprint never reached A's lane
    m = re.search(r"^B: .*final pose at [\d.]+ s: x (\S+) m, y (\S+) m", outs[1], re.M)
    assert m, outs[1]
    radius = sum(r.scenario.geometry.footprint_radius for r in fleet.robots)
    assert math.hypot(float(m.group(1)) - 20.0, float(m.group(2))) > radius


def test_bad_fleet_options_are_named(dds_env):
    env, _ = dds_env
    for args, said in ((["ros2", "fleet", "paper"], "scenario: 'paper' is a single robot's scenario, not a fleet"),
                       (["ros2", "sim", "--fleet", "paper"], "--fleet: 'paper' is a single robot's scenario"),
                       (["ros2", "fleet", "nosuch"], "nosuch"),
                       (["ros2", "sim", "--fleet", "fleet-handoff", "--robot", "Z"], "--robot: no robot named 'Z'"),
                       (["ros2", "sim", "--robot", "A"], "--robot: needs --fleet"),
                       (["ros2", "sim", "--fleet", "fleet-handoff", "--real-time"], "--real-time"),
                       (["ros2", "fleet", "fleet-handoff", "--policy", "catch-up"], "--policy"),
                       (["ros2", "sim", "paper", "--state", "w"], "--state, --resume: need --fleet"),
                       (["ros2", "sim", "--fleet", "fleet-handoff", "--resume"], "--resume: needs --state"),
                       (["ros2", "sim", "--fleet", "fleet-handoff", "--robot", "A", "--state", "/nonexistent/w",
                         "--resume"], "--resume: no saved world"),
                       (["ros2", "fleet", "fleet-handoff", "--rejoin", "-1"], "--rejoin")):
        res = subprocess.run(_mecanum(*args), env=env, capture_output=True, text=True, timeout=120)
        assert res.returncode == 2 and said in res.stderr, (args, res.stderr)


def test_a_swap_decided_live_over_dds(dds_env, tmp_path):
    # the crossing of issue 23: A, due first, is blocked; under reorder B goes first, over DDS too,
    # and the coordinator says so on fleet/events (decoded with the listener's own IDL)
    env, domain = dds_env
    fleet = _crossing(12.0).with_changes(policy="reorder")
    path = tmp_path / "crossing.toml"
    path.write_text(dump_fleet(fleet), encoding="utf-8")
    listener = _events(env, domain)
    try:
        fl, _ = _run(env, str(path), [["--robot", "A"], ["--robot", "B"]])
        heard, _ = listener.communicate(timeout=60)
    finally:
        _kill([listener])
    assert fl.returncode == 0, fl.stderr[-2000:]
    res = _check_equal(fleet, fl)
    assert res.swaps and "swap: t = " in fl.stdout
    events = [line.split("|") for line in heard.splitlines() if line.count("|") == 5]
    swaps = [e for e in events if e[0] == "swap"]
    (sw,) = res.swaps
    assert [(e[1], e[2], e[3]) for e in swaps] == [(sw.first, sw.zone, sw.then)]
    assert float(swaps[0][4]) == sw.predicted_gain and abs(float(swaps[0][5]) - sw.time) < 0.01
    delays = [e for e in events if e[0] == "delay"]
    assert len(delays) == len(res.messages) and {e[1] for e in delays} <= {"A", "B"}


def test_impaired_links_and_fleet_messages_stay_simulate_fleet(dds_env, tmp_path):
    # the fleet's own delay messages late and lossy (its message model), and every robot's link to
    # ros2 fleet impaired at the DDS level (odoms dropped, each held 2 ms): in lock-step the run is
    # still simulate_fleet's, sample for sample — zone visits and waits included, so no two robots
    # are ever in one zone, as simulate_fleet's (checked) run
    env, _ = dds_env
    doc = grid(2, 2, legs=1, spacing=3.0, seed=4, start_spread=6.0, blockages=1, policy="shared")
    fleet = parse_fleet(doc).with_changes(message_latency=0.5, message_loss=0.3)
    path = tmp_path / "crossing4-lossy.toml"
    path.write_text(dump_fleet(fleet), encoding="utf-8")
    fl, outs = _run(env, str(path), [["--robot", name, "--odom-loss", "0.01", "--latency", "0.002"]
                                     for name in fleet.names])
    assert fl.returncode == 0, fl.stderr[-2000:]
    res = _check_equal(fleet, fl)
    assert res.messages and res.min_clearance > 0 and not res.collided and not res.failures
    for zone in res.zones:  # one robot in a zone at a time
        spans = sorted((v.enter, v.exit) for v in zone.visits)
        assert all(a[1] <= b[0] for a, b in zip(spans, spans[1:])), zone
    dropped = [int(m.group(1)) for out in outs for m in re.finditer(r"; (\d+) odom dropped", out)]
    assert sum(dropped) > 0, outs  # the impairment happened
    for out in outs:
        m = re.search(r"answers p50 ([\d.]+) ms, p99 ([\d.]+) ms", out)
        assert m and float(m.group(1)) >= 2.0, out  # every answer waited at least the injected latency


def test_impairment_options_are_checked(dds_env):
    env, _ = dds_env
    for args, said in ((["--odom-loss", "1"], "--odom-loss: must be a probability"),
                       (["--odom-loss", "nan"], "--odom-loss"),
                       (["--latency", "-1"], "--latency: must be 0-10 s"),
                       (["--latency", "0.1", "--real-time"], "simulation time only")):
        res = subprocess.run(_mecanum("ros2", "sim", "paper-clear", *args), env=env, capture_output=True, text=True,
                             timeout=120)
        assert res.returncode == 2 and said in res.stderr, (args, res.stderr)


def test_a_restarted_robot_resumes(dds_env, tmp_path):
    # A's sim is killed (SIGKILL) mid-run; ros2 fleet loses it (the robot waiting for it is held),
    # A's sim started again with --resume goes on from its saved world; the fleet takes it back
    # where it was lost, and the run completes: every mission arrives, B still waited for A
    import json
    import signal
    import time

    env, domain = dds_env
    fleet = _crossing(12.0).with_changes(policy="independent")
    path = tmp_path / "crossing.toml"
    path.write_text(dump_fleet(fleet), encoding="utf-8")
    state = tmp_path / "worlds"
    sim = ["ros2", "sim", "--fleet", str(path), "--idle", "60", "--wait", "120", "--state", str(state)]
    a = subprocess.Popen(_mecanum(*sim, "--robot", "A"), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    b = subprocess.Popen(_mecanum(*sim, "--robot", "B"), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    listener = _events(env, domain)
    again = None
    try:
        fl = subprocess.Popen(_mecanum("ros2", "fleet", str(path), "--wait", "2", "--rejoin", "120"), env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:  # until A's world is past 4 s of simulated time
            try:
                if json.loads((state / "A.json").read_text())["k"] >= 400:
                    break
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.05)
        a.send_signal(signal.SIGKILL)
        a.wait(timeout=30)
        killed_at = json.loads((state / "A.json").read_text())["k"]
        time.sleep(4.0)  # past --wait: A is lost
        again = subprocess.Popen(_mecanum(*sim, "--robot", "A", "--resume"), env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
        out, errs = fl.communicate(timeout=300)
        heard, _ = listener.communicate(timeout=60)
    finally:
        _kill([p for p in (a, b, again, listener) if p is not None])
    assert fl.returncode == 0, (out, errs)
    assert "ros2 fleet: done" in out
    m = re.search(r"^A: \d+ samples, arrivals ([\d.]+) s, lost at ([\d.]+) s, rejoined at ([\d.]+) s", out, re.M)
    assert m, out
    lost, rejoined = float(m.group(2)), float(m.group(3))
    sa = fleet.robot("A").scenario
    ts = sa.controller.sample_time
    assert abs(lost - (sa.global_mission.start_time + ts * killed_at)) <= ts + 1e-9  # lost where its world stopped
    assert rejoined >= lost
    got = _arrivals(out)
    assert all(a is not None for arr in got.values() for a in arr), got  # every mission arrived
    assert re.search(r"^wait: B at zone 0 enter \(B\) for A from [\d.]+ to [\d.]+ s", out, re.M), out  # released
    events = [line.split("|") for line in heard.splitlines() if line.count("|") == 5]
    kinds = [(e[0], e[1]) for e in events]
    assert ("lost", "A") in kinds and ("rejoined", "A") in kinds
    assert kinds.index(("lost", "A")) < kinds.index(("rejoined", "A"))
