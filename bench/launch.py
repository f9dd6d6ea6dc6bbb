"""The printed start of eight-path, completed (issue 19, part 3): launch OCP + lap-tracking NMPC from 0.1 m/s.

Usage: ``.venv/bin/python bench/launch.py [--t-final T] [--no-limits] [--load-margin N] [--corridor W]
[--substeps K] [--seed S]``.
The launch OCP (0.1 m/s upright at (0, 40) -> the N = 40 minimum-time lap of (2.66) at tau = 10,
the comparison's actuator limits, loads >= the margin, corridor W) onto the lap OCP with the same load
margin and corridor (the eight-optimal lap) are cached under results/ (gitignored); the NMPC runs on the
exact-tire plant with the Sec. 2.6.3 noise and the soft load bounds of the same margin, with the RK4
substeps of a stable prediction at 0.1 m/s (`launch_nmpc_options`; ``--substeps`` overrides).  Metrics to bench/results/launch*.json, figure to results/launch*.png.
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
    ap.add_argument("--corridor", type=float, default=1.4, help="OCP corridor of the lap and the launch, m")
    ap.add_argument("--substeps", type=int, default=None, help="NMPC RK4 substeps (default: stable at 0.1 m/s)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    from singletrack.analysis.compare.cases import ACTUATOR_LIMITS
    from singletrack.analysis.lap_tracking import optimal_lap
    from singletrack.analysis.launch import launch_nmpc_options, launch_reference, plot_launch, run_launch
    from singletrack.ocp.maneuvers.launch import LaunchOptions
    from singletrack.ocp.maneuvers.options import ManeuverOptions

    lim = None if a.no_limits else ACTUATOR_LIMITS
    lm = f"_lm{a.load_margin:g}" if a.load_margin else ""
    tag = ("_nolimits" if a.no_limits else "_limits") + f"_m{a.load_margin:g}_w{a.corridor:g}"
    c0 = time.process_time()
    lap = optimal_lap("eight-laptime", cache=ROOT / "results" / f"eight_ocp_N40_w{a.corridor:g}{lm}.npz",
                      load_margin=a.load_margin, corridor=a.corridor)
    ref = launch_reference(lap, options=LaunchOptions(actuator_limits=lim, load_margin=a.load_margin,
                                                      maneuver=ManeuverOptions(corridor=a.corridor)),
                           cache=ROOT / "results" / f"eight_launch_tau10{tag}.npz")
    c1 = time.process_time()
    o = launch_nmpc_options(ref)
    if a.substeps is not None:
        from dataclasses import replace

        o = replace(o, substeps=a.substeps)
    run = run_launch(ref, t_final=a.t_final, seed=a.seed, actuator_limits=lim, options=o,
                     load_margin=a.load_margin if a.load_margin > 0 else None, progress=print)
    c2 = time.process_time()
    tag += (f"_T{a.t_final:g}" if a.t_final else "") + (f"_k{a.substeps}" if a.substeps else "") \
        + (f"_seed{a.seed}" if a.seed else "")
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
