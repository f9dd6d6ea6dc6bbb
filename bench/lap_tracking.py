"""Closed-loop tracking of the minimum-time lap on agile-eight or the eight (issue 19, part 1): lap time, corridor, lift.

Usage: ``.venv/bin/python bench/lap_tracking.py [--lap agile-eight-laptime|eight-laptime] [--no-noise]
[--smooth-plant] [--no-filter] [--limits] [--load-margin N] [--ocp-load-margin N] [--corridor M]
[--ocp CORRIDOR PHI_MAX_DEG SLIP_MARGIN] [--seed S]``.
The goal's runs: agile-eight ``--ocp 1.4 52 0.85 --load-margin 250``; the eight ``--lap eight-laptime
--ocp 1.4 55 0.9 --ocp-load-margin 250 --load-margin 250`` (the lap OCP with loads >= 250 N and the
corridor 1.4 m; seeds 0-7); every variant tried, with its numbers, is in docs/reproduction.md
("Beyond the dissertation: tracking the minimum-time lap").
The OCP lap (N = 40, 7.730 s) is cached in results/agile_eight_ocp_N40.npz (gitignored); the metrics go to
bench/results/lap_tracking*.json and the figure to results/lap_tracking.png.  Timings: CPU time, on a
2-core machine shared with other jobs.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-noise", action="store_true")
    ap.add_argument("--smooth-plant", action="store_true", help="plant = the prediction model (coupled_smooth)")
    ap.add_argument("--no-filter", action="store_true")
    ap.add_argument("--limits", action="store_true", help="the comparison's actuator limits (lambda in +-0.1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--load-margin", type=float, default=None, help="soft bound F_fz, F_rz >= this, N")
    ap.add_argument("--ocp", type=float, nargs=3, default=None, metavar=("CORRIDOR", "PHI_MAX_DEG", "SLIP_MARGIN"),
                    help="track the lap OCP solved with these tightened bounds (default: the optimum's 1.5 55 0.9)")
    ap.add_argument("--ocp-load-margin", type=float, default=0.0,
                    help="the lap OCP's normal loads >= this, N (0: the optimum's physical bound)")
    ap.add_argument("--corridor", type=float, default=None, help="soft bound |e_n| <= this in the NMPC, m")
    ap.add_argument("--lap", default="agile-eight-laptime", choices=("agile-eight-laptime", "eight-laptime"),
                    help="the lap OCP to track: (2.67) or (2.66)")
    a = ap.parse_args()
    from singletrack.analysis.compare.cases import ACTUATOR_LIMITS
    from singletrack.analysis.lap_tracking import optimal_lap, plot_lap_tracking, run_lap_tracking

    c0 = time.process_time()
    stem = "agile_eight" if a.lap == "agile-eight-laptime" else "eight"
    lm = f"_lm{a.ocp_load_margin:g}" if a.ocp_load_margin else ""
    if a.ocp is None:
        ref = optimal_lap(a.lap, cache=ROOT / "results" / f"{stem}_ocp_N40{lm}.npz", load_margin=a.ocp_load_margin)
    else:
        w, phi, sm = a.ocp
        ref = optimal_lap(a.lap, cache=ROOT / "results" / f"{stem}_ocp_N40_w{w:g}_phi{phi:g}_sm{sm:g}{lm}.npz",
                          load_margin=a.ocp_load_margin, corridor=w, phi_max_deg=phi, slip_margin=sm)
    c1 = time.process_time()
    run = run_lap_tracking(ref, noise=not a.no_noise, plant_tire="coupled_smooth" if a.smooth_plant else "coupled",
                           filtered=not a.no_filter, seed=a.seed,
                           corridor=a.corridor, load_margin=a.load_margin, curve=a.lap,
                           actuator_limits=ACTUATOR_LIMITS if a.limits else None)
    c2 = time.process_time()
    tag = "".join(s for s, on in (("_nonoise", a.no_noise), ("_smooth", a.smooth_plant), ("_nofilter", a.no_filter),
                                  ("_limits", a.limits)) if on) \
        + (f"_margin{a.load_margin:g}" if a.load_margin is not None else "") \
        + (f"_corridor{a.corridor:g}" if a.corridor is not None else "") \
        + ("_ocp{:g}_{:g}_{:g}".format(*a.ocp) if a.ocp else "") + lm + (f"_seed{a.seed}" if a.seed else "")
    tag = ("" if a.lap == "agile-eight-laptime" else "_eight") + tag
    fig = plot_lap_tracking(run, ROOT / "results" / f"lap_tracking{tag}.png", curve=a.lap)
    m = {k: v for k, v in run.metrics.items() if not k.startswith("_")}
    m.update(seed=a.seed, reference_cpu_s=c1 - c0, closed_loop_cpu_s=c2 - c1, figure=str(fig), options=vars(a),
             note="CPU times on a 2-core machine shared with other jobs")
    out = ROOT / "bench" / "results" / f"lap_tracking{tag}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(m, indent=1))
    print(json.dumps(m, indent=1))


if __name__ == "__main__":
    main()
