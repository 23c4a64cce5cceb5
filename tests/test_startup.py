"""The first run (issue 25): a compilation is said on stderr as it starts — first, before anything
else the command prints there — and only when numba really compiles; ``mecanum warmup`` compiles
every path ahead, after which no command compiles."""

from __future__ import annotations

import io
import os
import subprocess
import sys

from rich.console import Console

from mecanum.cli.common import _CompileNotice, announce_compiling

NOTICE = "compiling the simulator for this machine, once"


def _mecanum(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mecanum", *args], capture_output=True, text=True, env=env,
                          timeout=900)


def test_the_notice_is_said_on_a_cache_miss_only():
    from numba import njit
    from numba.core import event

    out = io.StringIO()
    console = Console(file=out, width=200)
    listeners = [x for x in event._registered.get("numba:compile", ())]
    notice = _CompileNotice(console)
    listener = type("L", (event.Listener,), {"on_start": lambda self, e: notice.on_start(e),
                                             "on_end": lambda self, e: notice.on_end(e)})()
    event.register("numba:compile", listener)
    try:
        @njit  # no cache: compiled here, in this test
        def f(x):
            return x + 1

        assert out.getvalue() == ""
        assert f(1) == 2
        said = out.getvalue()
        assert said.startswith(NOTICE) and notice.count >= 1
        assert f(2) == 3  # compiled already: nothing more is said
        assert out.getvalue() == said
        assert f(2.5) == 3.5  # a new signature is compiled: counted, the notice not repeated
        assert out.getvalue().count(NOTICE) == 1 and notice.count >= 2
    finally:
        event.unregister("numba:compile", listener)
    assert [x for x in event._registered.get("numba:compile", ())] == listeners
    announce_compiling(console)  # once per process, whatever the number of calls
    announce_compiling(console)
    try:
        assert sum(isinstance(getattr(x, "notice", None), _CompileNotice)
                   for x in event._registered["numba:compile"]) == 1
    finally:
        for x in list(event._registered["numba:compile"]):
            if isinstance(getattr(x, "notice", None), _CompileNotice):
                event.unregister("numba:compile", x)


def test_a_cold_simulate_says_it_compiles_first_and_a_warm_one_says_nothing(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "COLUMNS": "200"}
    cold = _mecanum("simulate", "paper-clear", "--no-plots", "--out", str(tmp_path / "a"), env=env)
    assert cold.returncode == 0, cold.stderr
    assert cold.stderr.splitlines()[0].startswith(NOTICE), cold.stderr
    assert "mecanum warmup" in cold.stderr.splitlines()[0]
    assert NOTICE not in cold.stdout and "Table 2" in cold.stdout  # stdout is the run's own
    warm = _mecanum("simulate", "paper-clear", "--no-plots", "--out", str(tmp_path / "b"), env=env)
    assert warm.returncode == 0 and "compil" not in warm.stderr, warm.stderr
    assert warm.stdout.replace(str(tmp_path / "b"), "X") == cold.stdout.replace(str(tmp_path / "a"), "X")


def test_warmup_compiles_every_path_then_finds_everything_cached(tmp_path):
    from mecanum.cli.app import WARMUP_STEPS

    env = {**os.environ, "COLUMNS": "200"}
    first = _mecanum("warmup", env=env)
    assert first.returncode == 0, first.stderr
    for label, _ in WARMUP_STEPS:
        assert label in first.stdout
    again = _mecanum("warmup", env=env)
    assert again.returncode == 0, again.stderr
    assert "everything was cached" in again.stdout, again.stdout
    assert again.stdout.count("cached  ") == len(WARMUP_STEPS)
    # and after it, the commands it stands for compile nothing
    for args in (("simulate", "paper", "--no-plots"), ("montecarlo", "paper-random", "--runs", "3", "--no-plots"),
                 ("simulate", "fleet-handoff", "--no-plots")):
        res = _mecanum(*args, "--out", str(tmp_path / args[0] / args[1]), env=env)
        assert res.returncode == 0 and NOTICE not in res.stderr, (args, res.stderr)
