"""Killed runs (SIGTERM, SIGKILL at random moments) leave ``--out`` with the previous complete
outputs or the new complete ones: never a truncated file, never a temporary under a final name, and
after SIGTERM no temporary at all."""

from __future__ import annotations

import filecmp
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from mecanum.report.outputs import COMMIT_PREFIX, STAGE_PREFIX, read_manifest, recover

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

COMMANDS = {
    # command, arguments before/after, the previous run's seed and the killed run's seed
    "simulate": (["simulate", "paper-clear"], "o", 1, 2),
    "montecarlo": (["montecarlo", "paper", "--runs", "40"], "o", 1, 100),
    "animate": (["animate", "paper-clear", "--fps", "1", "--speed", "8", "--width", "240", "--height", "160"], "o/run.gif", 1, 2),
}
KILLS = 2  # per command and signal


def _argv(args: list[str], out: Path, seed: int) -> list[str]:
    return [sys.executable, "-m", "mecanum", *args, "--seed", str(seed), "--out", str(out)]


def _run(args: list[str], out: Path, seed: int) -> None:
    proc = subprocess.run(_argv(args, out, seed), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


def _visible(folder: Path) -> dict[str, Path]:
    return {p.name: p for p in folder.iterdir() if not p.name.startswith(".")}


def _same_as(folder: Path, reference: Path) -> bool:
    """``folder``'s visible files are exactly ``reference``'s, byte for byte."""
    mine, ref = _visible(folder), _visible(reference)
    if set(mine) != set(ref):
        return False
    return all(filecmp.cmp(mine[n], ref[n], shallow=False) for n in ref)


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    """For each command, the complete outputs of the previous run (A) and of the killed one (B)."""
    root = tmp_path_factory.mktemp("refs")
    refs = {}
    for name, (args, rel, seed_a, seed_b) in COMMANDS.items():
        a, b = root / name / "a", root / name / "b"
        _run(args, a / rel if name == "animate" else a, seed_a)
        start = time.monotonic()
        _run(args, b / rel if name == "animate" else b, seed_b)
        refs[name] = (a, b, time.monotonic() - start)
    return refs


def _check_folder(folder: Path, a: Path, b: Path, sig: int, why: str) -> None:
    hidden = [p.name for p in folder.iterdir() if p.name.startswith(".")]
    if sig == signal.SIGTERM:
        assert hidden == [], f"{why}: SIGTERM left {hidden}"
    else:
        assert all(h.startswith((STAGE_PREFIX, COMMIT_PREFIX)) for h in hidden), f"{why}: {hidden}"
        if any(h.startswith(COMMIT_PREFIX) for h in hidden):  # killed inside the commit: finish it
            recover(folder)
        recover(folder)  # the next command's start
        assert [p.name for p in folder.iterdir() if p.name.startswith(".")] == []
    old, new = _same_as(folder, a), _same_as(folder, b)
    assert old or new, f"{why}: a mixed or partial folder: {sorted(_visible(folder))}"
    for command in ("simulate", "montecarlo"):
        doc = read_manifest(folder, command)
        if doc is not None:
            for f in doc["files"]:
                assert (folder / f["name"]).stat().st_size == f["bytes"], why


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_killed_run_leaves_the_old_or_the_new_outputs(tmp_path, references, command, sig):
    args, rel, _, seed_b = COMMANDS[command]
    a, b, duration = references[command]
    rng = random.Random()
    seed = rng.randrange(2**32)
    rng.seed(seed)
    for k in range(KILLS):
        work = tmp_path / f"run{k}"
        subprocess.run(["cp", "-a", str(a), str(work)], check=True)
        target = work / rel if command == "animate" else work
        folder = target.parent if command == "animate" else target
        delay = rng.uniform(0.3, 1.1 * duration)
        why = f"{command}, signal {sig}, kill at {delay:.2f} s of ~{duration:.2f} s (random seed {seed})"
        proc = subprocess.Popen(_argv(args, target, seed_b), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(delay)
        proc.send_signal(sig)
        try:
            _, stderr = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:  # pragma: no cover
            proc.kill()
            pytest.fail(f"{why}: did not stop within 60 s of the signal")
        if proc.returncode != 0:  # 0: it had finished before the signal
            # SIGTERM: 143 once the command runs (-15 while Python was still starting)
            expected = {128 + sig, -sig} if sig == signal.SIGTERM else {-sig}
            assert proc.returncode in expected, f"{why}: exit {proc.returncode}: {stderr[-1500:]!r}"
        _check_folder(folder, a if command != "animate" else a / "o", b if command != "animate" else b / "o", sig, why)


def test_a_signal_while_the_stage_is_created_leaves_nothing(tmp_path, monkeypatch):
    """The window the loop once hit under load, hit every time: SIGTERM right after the staging
    folder is made, before it is recorded. The signal waits until it is recorded; then the
    command's cleanup removes it (before: the folder stayed behind)."""
    from rich.console import Console

    from mecanum.cli.common import output_folder
    from mecanum.report import outputs

    class Terminated(Exception):
        pass

    def on_term(signum, frame):
        raise Terminated

    real_mkdir = Path.mkdir

    def mkdir_then_signal(self, *a, **k):
        real_mkdir(self, *a, **k)
        if self.name.startswith(STAGE_PREFIX):
            signal.raise_signal(signal.SIGTERM)

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        monkeypatch.setattr(Path, "mkdir", mkdir_then_signal)
        out = tmp_path / "o"
        with pytest.raises(Terminated):
            with output_folder(Console(file=open(os.devnull, "w")), out, "simulate", ("summary.json",)) as o:
                (o.stage / "summary.json").write_text("{}")
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert outputs.STAGE_PREFIX == STAGE_PREFIX
    assert not out.exists() or list(out.iterdir()) == []  # no staging folder (out itself was this run's)


def test_a_signal_that_a_library_wraps_in_its_own_error_still_ends_as_terminated():
    # found by the kill test: SIGTERM while matplotlib's ft2font initialised became
    # "ImportError: initialization failed", a traceback and exit 1
    code = textwrap.dedent('''
        import os, signal, sys
        from mecanum.cli import app as cli
        def boom() -> None:
            try:
                os.kill(os.getpid(), signal.SIGTERM)
            except BaseException:
                raise ImportError("initialization failed")
        cli.app.command("boom")(boom)
        sys.argv = ["mecanum", "boom"]
        cli.main()
    ''')
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 128 + signal.SIGTERM, res.stderr
    assert "terminated (SIGTERM)" in res.stderr and "Traceback" not in res.stderr
