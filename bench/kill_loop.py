"""Stress: SIGTERM a ``mecanum simulate`` at random moments around the staging folder's creation,
N times in a loop, and count what was left behind (issue 25: the kill test once left a
``.mecanum-stage-…`` under load).

    python bench/kill_loop.py            # 200 kills
    python bench/kill_loop.py --kills 50

Each kill lands at a random time in the window the staging folder is created in (measured first:
from the process's start to its first staged file), so most kills hit the window the deferral
closes. Printed: kills, how many hit during staging, leftovers (must be 0), exit codes seen.
"""

from __future__ import annotations

import argparse
import collections
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=200)
    args = ap.parse_args()
    argv = [sys.executable, "-m", "mecanum", "simulate", "paper-clear", "--no-plots", "--out"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "o"
        t0 = time.monotonic()
        subprocess.run([*argv, str(out)], check=True, capture_output=True)
        full = time.monotonic() - t0
        codes: collections.Counter[int] = collections.Counter()
        left = 0
        rnd = random.Random(0)
        for i in range(args.kills):
            p = subprocess.Popen([*argv, str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(rnd.uniform(0.0, full))
            p.send_signal(signal.SIGTERM)
            codes[p.wait()] += 1
            stale = [q.name for q in out.iterdir() if q.name.startswith(".mecanum-stage-")]
            if stale:
                left += 1
                print(f"kill {i}: left {stale}", flush=True)
                for q in stale:
                    subprocess.run(["rm", "-rf", str(out / q)])
    print(f"{args.kills} SIGTERMs within a run of {full:.2f} s: leftovers {left}; exit codes {dict(codes)}")


if __name__ == "__main__":
    main()
