"""The printed start of eight-path, completed (issue 19, part 3): launch OCP + lap-tracking NMPC from 0.1 m/s.

Usage: ``.venv/bin/python bench/launch.py [--t-final T] [--no-limits] [--load-margin N] [--seed S]``.
The launch OCP (0.1 m/s upright at (0, 40) -> the N = 40 minimum-time lap of (2.66) at tau = 10,
the comparison's actuator limits, loads >= the margin) and the lap are cached under results/
(gitignored); the NMPC runs on the exact-tire plant with the Sec. 2.6.3 noise and the soft load
bounds of the same margin.  Metrics to bench/results/launch*.json, figure to results/launch*.png.
CPU times on a 2-core machine shared with other jobs.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-final", type=float, default=None, help="simulated time, s (default 1.1 standing laps)")
    ap.add_argument("--no-limits", action="store_true", help="without the comparison's actuator limits")
    ap.add_argument("--load-margin", type=float, default=250.0, help="OCP and NMPC load margin, N")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    from singletrack.analysis.compare.cases import ACTUATOR_LIMITS
    from singletrack.analysis.lap_tracking import optimal_lap
    from singletrack.analysis.launch import launch_reference, plot_launch, run_launch
    from singletrack.ocp.maneuvers.launch import LaunchOptions

    lim = None if a.no_limits else ACTUATOR_LIMITS
    tag = ("_nolimits" if a.no_limits else "_limits") + f"_m{a.load_margin:g}"
    c0 = time.process_time()
    lap = optimal_lap("eight-laptime", cache=ROOT / "results" / "eight_ocp_N40.npz")
    ref = launch_reference(lap, options=LaunchOptions(actuator_limits=lim.as_dict() if lim else None,
                                                      load_margin=a.load_margin),
                           cache=ROOT / "results" / f"eight_launch_tau10{tag}.npz")
    c1 = time.process_time()
    run = run_launch(ref, t_final=a.t_final, seed=a.seed, actuator_limits=lim,
                     load_margin=a.load_margin if a.load_margin > 0 else None)
    c2 = time.process_time()
    tag += (f"_T{a.t_final:g}" if a.t_final else "") + (f"_seed{a.seed}" if a.seed else "")
    fig = plot_launch(run, ROOT / "results" / f"launch{tag}.png", t_max=a.t_final or 8.0)
    m = {k: v for k, v in run.metrics.items() if not k.startswith("_")}
    m.update(seed=a.seed, reference_cpu_s=c1 - c0, closed_loop_cpu_s=c2 - c1, figure=str(fig), options=vars(a),
             note="CPU times on a 2-core machine shared with other jobs")
    out = ROOT / "bench" / "results" / f"launch{tag}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(m, indent=1, default=str))
    print(json.dumps(m, indent=1, default=str))


if __name__ == "__main__":
    main()
