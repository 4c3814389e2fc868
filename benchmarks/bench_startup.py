"""Start-up time of the command line: a command's parse, imports and scene, beyond the
interpreter's own start.

    python benchmarks/bench_startup.py            # median of 7 runs each
    python benchmarks/bench_startup.py --repeat 15

Each line runs in a fresh process and is timed from outside (wall clock, median); the
figure that matters is the time beyond ``python -c pass`` (the target: under 0.3 s for a
command's ``--help`` and for reading a scene file).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CASES = {
    "python -c pass": ["-c", "pass"],
    "import dynmtf": ["-c", "import dynmtf"],
    "dynmtf --help": ["-m", "dynmtf.cli.main", "--help"],
    "dynmtf restore --help": ["-m", "dynmtf.cli.main", "restore", "--help"],
    "dynmtf mtf --help": ["-m", "dynmtf.cli.main", "mtf", "--help"],
    "read a scene file": [
        "-c",
        "from dynmtf.mtf.scene import load_scene; "
        f"load_scene({str(ROOT / 'samples/scenes/paper.toml')!r}).for_frame()",
    ],
}


def _time(args: list[str], repeat: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, *args], env=env, capture_output=True, check=True)
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    base = None
    print(f"median of {args.repeat} fresh processes each")
    for name, cmd in CASES.items():
        t = _time(cmd, args.repeat)
        base = t if base is None else base
        extra = "" if name == "python -c pass" else f"   {t - base:6.3f} s beyond the interpreter"
        print(f"  {name:<24} {t:6.3f} s{extra}")


if __name__ == "__main__":
    main()
