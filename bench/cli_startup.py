"""Start-up time of the command line: ``singletrack --help`` against a bare ``python -c pass``.

Each command is run ``REPEATS`` times in a fresh process and the median wall
time is kept (the first runs also warm the file cache).  Measured in the same
run: the baseline ``python -c pass`` (interpreter start alone), ``python -m
singletrack --help``, the installed ``singletrack`` script, and ``python -m
singletrack COMMAND --help`` for every command.  Goal: ``--help`` in at most
``GOAL_S`` = 1 s (the command modules import no numerics until a handler runs,
`singletrack.cli`).

Run: ``.venv/bin/python bench/cli_startup.py``; writes ``bench/results/cli_startup.json``.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from singletrack.cli import COMMANDS

REPEATS = 5
GOAL_S = 1.0


def median_wall(argv: list[str], repeats: int = REPEATS) -> float:
    """Median wall time of ``argv`` run ``repeats`` times to completion, s (each must exit 0)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def installed_script() -> str | None:
    """The ``singletrack`` console script beside this interpreter, else the one on PATH."""
    beside = Path(sys.executable).with_name("singletrack")
    return str(beside) if beside.exists() else shutil.which("singletrack")


def main() -> dict:
    py = sys.executable
    script = installed_script()
    rows = {"python -c pass": median_wall([py, "-c", "pass"]),
            "python -m singletrack --help": median_wall([py, "-m", "singletrack", "--help"])}
    if script is not None:
        rows["singletrack --help"] = median_wall([script, "--help"])
    commands = {c.NAME: median_wall([py, "-m", "singletrack", c.NAME, "--help"]) for c in COMMANDS}
    baseline = rows["python -c pass"]
    worst = max([v for k, v in rows.items() if k != "python -c pass"] + list(commands.values()))
    result = {
        "benchmark": "cli_startup",
        "repeats": REPEATS,
        "statistic": "median wall time, s",
        "python": sys.version.split()[0],
        "cpus": os.cpu_count(),
        "median_s": rows,
        "command_help_median_s": commands,
        "ratio_to_python_c_pass": {k: v / baseline for k, v in rows.items()},
        "installed_script": script,
        "goal_s": GOAL_S,
        "worst_help_s": worst,
        "goal_met": worst <= GOAL_S,
    }
    out = Path(__file__).resolve().parent / "results" / "cli_startup.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, out)
    for k, v in rows.items():
        print(f"{k:32s} {v * 1e3:8.1f} ms  ({v / baseline:.1f}x python -c pass)")
    for k, v in commands.items():
        print(f"{'singletrack ' + k + ' --help':32s} {v * 1e3:8.1f} ms")
    print(f"worst --help {worst:.3f} s; goal <= {GOAL_S:g} s: {'met' if result['goal_met'] else 'NOT met'}; "
          f"wrote {out}")
    return result


if __name__ == "__main__":
    main()
