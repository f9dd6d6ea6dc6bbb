"""``singletrack campaign``: many closed-loop runs on dask.distributed, resumable (issue 17).

``singletrack campaign robustness --scenario S --controllers nmpc,eic,velocity-field --samples N --seed K
--t-final S --workers W [--scheduler ADDR] [--resume] --out DIR``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from singletrack.cli.arguments import Parser, add_out, integer, positive

NAME = "campaign"
HELP = "Monte Carlo robustness campaigns on dask.distributed (local cores or a cluster), resumable"
DESCRIPTION = ("Runs many independent closed loops on a dask LocalCluster (one single-thread worker per core) or on "
               "a running scheduler (--scheduler tcp://HOST:8786); every finished case is committed to "
               "DIR/records.sqlite at once, so --resume after a crash re-runs only the missing cases. "
               "DIR/summary.json is rewritten as cases finish.")
#: `singletrack.analysis.compare.CONTROLLERS` and the compared scenarios (copied: --help imports no numerics).
CONTROLLERS = ("nmpc", "eic", "velocity-field")
SCENARIOS = ("eight-tracking", "eight-path", "agile-eight")
#: `singletrack.analysis.campaign.PERTURBED` (copied for --help).
PERTURBED = ("m", "h_b", "tire_stiffness", "delay", "noise")


def _controllers(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in CONTROLLERS]
    if not names or bad:
        raise argparse.ArgumentTypeError(f"--controllers = {text!r}; accepted: a comma-separated subset of "
                                         f"{','.join(CONTROLLERS)}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"--controllers = {text!r}; accepted: each controller at most once")
    return names


def _add_engine_arguments(p) -> None:
    p.add_argument("--workers", type=integer("--workers", minimum=1), default=None, metavar="W",
                   help="worker processes of the local cluster, one thread each (default: the cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="address of a running dask scheduler (tcp://HOST:8786) instead of a local cluster")
    p.add_argument("--connect-timeout", type=positive("--connect-timeout", "s"), default=10.0, metavar="S",
                   help="wait for --scheduler at most this long, s (default: %(default)s)")
    p.add_argument("--resume", action="store_true",
                   help="continue the campaign in --out: run only the cases it has no record of")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_arguments(parser):
    """The sub-commands of ``singletrack campaign``; returns ``parser``."""
    sub = parser.add_subparsers(dest="campaign", metavar="KIND", parser_class=Parser, required=True)
    p = sub.add_parser("robustness", help="success rates of controllers over perturbed plants (Monte Carlo)",
                       description="Draws N perturbed plants (mass, CoG height, tire stiffness factors, "
                                   "measurement delay, noise factor) and runs every controller on each; "
                                   "summary.json has per-controller success rates with exact binomial 95% "
                                   "intervals, failure modes and error distributions.")
    p.add_argument("--scenario", choices=SCENARIOS, default="eight-tracking",
                   help="scenario (default: %(default)s)")
    p.add_argument("--controllers", type=_controllers, default=CONTROLLERS, metavar="LIST",
                   help="comma-separated controllers (default: nmpc,eic,velocity-field)")
    p.add_argument("--samples", type=integer("--samples", minimum=1), required=True, metavar="N",
                   help="perturbed plants; every controller runs on each")
    p.add_argument("--seed", type=integer("--seed", minimum=0), default=0, metavar="K",
                   help="campaign seed: sample i is drawn from default_rng([K, i]) (default: %(default)s)")
    p.add_argument("--t-final", type=positive("--t-final", "s"), required=True, metavar="S",
                   help="simulated time of each run, s")
    p.add_argument("--perturb", action="append", default=[], metavar="NAME=DIST",
                   help=f"distribution of a perturbed quantity ({', '.join(PERTURBED)}): uniform:LOW,HIGH, "
                        "normal:MEAN,STD[,LOW,HIGH], choice:V1,V2,... or none; repeatable. Default: "
                        "m, h_b, tire_stiffness factors uniform:0.8,1.2; delay choice:0,0.01,0.02 s; "
                        "noise uniform:1,3")
    p.add_argument("--nmpc-horizon", type=integer("--nmpc-horizon", minimum=2), default=None, metavar="N",
                   help="NMPC horizon (default: the comparison's, 40; 20 is the quick set's)")
    p.add_argument("--max-run-wall", type=positive("--max-run-wall", "s"), default=None, metavar="S",
                   help="wall-clock budget per run, s; a run past it is stopped and counted as failed")
    _add_engine_arguments(p)
    add_out(p, None, "results/campaign-robustness")
    return parser


def run(args) -> int:
    """Run the campaign (`singletrack.analysis.campaign.run_robustness`), print the success rates; exit status 0."""
    from singletrack.analysis.campaign import parse_perturbations, run_robustness

    out = args.out or Path("results") / "campaign-robustness"
    perturbations = parse_perturbations(args.perturb)  # ConfigError (status 2) before anything runs
    t0 = time.perf_counter()
    result = run_robustness(args.scenario, args.controllers, args.samples, args.seed, args.t_final, out,
                            perturbations=perturbations, workers=args.workers, scheduler=args.scheduler,
                            resume=args.resume, nmpc_horizon=args.nmpc_horizon, max_run_wall_s=args.max_run_wall,
                            progress=not args.no_progress, connect_timeout_s=args.connect_timeout)
    s = result.summary
    for c, r in s["success_rate"].items():
        ci = r["ci95"]
        ci_text = f" (95% CI {100 * ci[0]:.0f}-{100 * ci[1]:.0f}%)" if ci else ""
        modes = ", ".join(f"{k} {v}" for k, v in s["failure_modes"][c].items() if v)
        rate = f"{100 * r['rate']:.0f}%" if r["rate"] is not None else "-"
        print(f"{c}: {r['successes']}/{r['n']} succeeded, {rate}{ci_text}" + (f"; {modes}" if modes else ""))
    print(f"{s['cases_done']}/{s['cases_total']} cases recorded ({s['cases_failed']} failed, {result.ran} run now) "
          f"on {s['workers']} workers in {time.perf_counter() - t0:.0f} s; wrote {out}/records.sqlite, summary.json")
    return 0
