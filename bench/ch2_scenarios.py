"""Run the four Ch.2 scenarios as specified, the augmented velocity-field variant and the Fig. 2.16 sweep.

    .venv/bin/python bench/ch2_scenarios.py [--out results/ch2]

Prints one line per run and writes bench/results/ch2_scenarios.json (metrics per run); the
runs' data and figures go under --out. These are the numbers of docs/reproduction.md.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from singletrack.analysis.scenarios import run_scenario

RUNS = [
    ("general", {}),
    ("eight-tracking", {}),
    ("eight-path", {}),
    ("agile-eight", {}),
    ("eight-path", {"v0": 0.0, "variant": "augmented", "t_final": 82.0}),
    ("agile-eight", {"v0": 0.0, "variant": "augmented"}),
] + [("eight-path", {"v0": 0.0, "variant": "augmented", "t_final": 82.0, "beta_2": b}) for b in (0.0, 20.0, 50.0)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results") / "ch2")
    args = parser.parse_args()
    rows = []
    for name, kw in RUNS:
        tag = name + "".join(f"_{k}={v}" for k, v in kw.items())
        m = run_scenario(name, out=args.out / tag, **kw).metrics
        m["run"] = tag
        rows.append(m)
        lap = "-" if m["lap_time_s"] is None else f"{m['lap_time_s']:.1f}"
        print(f"{tag:70s} {m['termination']:10s} t={m['t_end_s']:6.1f}s rms={m['rms_position_error_m']:6.2f} "
              f"max={m['max_position_error_m']:6.2f} lap={lap:>6s} roll={m['max_roll_deg']:5.1f} "
              f"steer={m['max_steer_deg']:5.1f} lfs={m['max_slip_ratio_front']:.3f} "
              f"lrs={m['max_slip_ratio_rear']:.3f} gf={m['max_slip_angle_front_deg']:5.2f} "
              f"gr={m['max_slip_angle_rear_deg']:5.2f} wall={m['wall_time_s']:.1f}s")
    path = Path(__file__).resolve().parent / "results" / "ch2_scenarios.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rows, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
