"""``singletrack campaign``: many independent cases on dask.distributed, resumable (issue 17).

``singletrack campaign robustness --scenario S --controllers nmpc,eic,velocity-field --samples N --seed K
--t-final S --workers W [--scheduler ADDR] [--resume] --out DIR``

``singletrack campaign sweep --kind topp|ocp --parameter P (--values V1,V2,... | --range LOW,HIGH --samples N)
[--path ... --model ... --grid ... | --maneuver ... -N ...] --workers W [--scheduler ADDR] [--resume] --out DIR``

``singletrack campaign doa --system NAME --samples N --seed K [--t-final S] [--chunk C] [--speed V] --workers W
[--scheduler ADDR] [--resume] --out DIR``
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from singletrack.cli.arguments import Parser, add_out, integer, positive

NAME = "campaign"
HELP = "robustness Monte Carlo, sweeps and DOA sampling on dask.distributed (local cores or a cluster), resumable"
DESCRIPTION = ("Runs many independent cases (closed loops, TOPP or OCP solves, chunks of DOA samples) on a dask "
               "LocalCluster (one single-thread worker per core, each building its solvers once) or on a running "
               "scheduler (--scheduler tcp://HOST:8786); every finished case is committed to DIR/records.sqlite at "
               "once, so --resume after a crash re-runs only the missing cases. DIR/summary.json is rewritten as "
               "cases finish; DIR/report.html is the interactive report.")
#: `singletrack.analysis.compare.CONTROLLERS` and the compared scenarios (copied: --help imports no numerics).
CONTROLLERS = ("nmpc", "eic", "velocity-field")
#: `singletrack.analysis.compare.cases.KNOWN_CONTROLLERS`: also accepted by --controllers, not run by default.
KNOWN_CONTROLLERS = (*CONTROLLERS, "nmpc-multistage")
SCENARIOS = ("eight-tracking", "eight-path", "agile-eight")
#: `singletrack.analysis.campaign.PERTURBED` (copied for --help).
PERTURBED = ("m", "h_b", "tire_stiffness", "delay", "noise")
#: `singletrack.analysis.campaign.sweep.SWEEP_PARAMETERS`, the TOPP paths/models and the maneuvers (copied for --help).
SWEEP_PARAMETERS = {"topp": ("mu", "grid"),
                    "ocp": ("corridor", "slip_margin", "phi_max_deg", "steer_max_deg", "steer_rate_max", "v_min",
                            "friction_scale", "h_b")}
TOPP_PATHS = ("eight", "agile-eight", "general", "eight-25m")
MANEUVERS = ("agile-eight-laptime", "eight-laptime", "lane-change")
#: `singletrack.analysis.campaign.doa.DOA_SYSTEMS` at start-up (copied for --help).
DOA_SYSTEMS = ("stationary-bicycle", "gyro-bicycle", "rider-bicycle", "van-der-pol", "motorcycle-eic",
               "motorcycle-nmpc")


def _numbers(option: str, count: int | None = None):
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(",") if v.strip())
        except ValueError:
            values = ()
        if not values or (count is not None and len(values) != count) or not all(math.isfinite(v) for v in values):
            what = f"{count} comma-separated numbers" if count else "comma-separated numbers"
            raise argparse.ArgumentTypeError(f"{option} = {text!r}; accepted: {what}")
        return values

    return parse


def _controllers(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in KNOWN_CONTROLLERS]
    if not names or bad:
        raise argparse.ArgumentTypeError(f"--controllers = {text!r}; accepted: a comma-separated subset of "
                                         f"{','.join(KNOWN_CONTROLLERS)}")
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

    p = sub.add_parser("sweep", help="TOPP or OCP lap time against one parameter: one case per value",
                       description="One case per value of one parameter: the TOPP lap time against mu (friction "
                                   "coefficient / road-friction factor) or the grid, or the minimum-time OCP lap "
                                   "against a ManeuverOptions field (corridor half width, slip margin, lean and steer "
                                   "limits) or a parameter of the motorcycle (friction_scale: a factor on the tire "
                                   "laws' force gains and so on their peak friction; h_b: the CoG height, m). "
                                   "summary.json has the per-value status and lap time.")
    p.add_argument("--kind", choices=tuple(SWEEP_PARAMETERS), required=True, help="topp or ocp")
    p.add_argument("--parameter", required=True, metavar="P",
                   help="swept parameter; topp: " + ", ".join(SWEEP_PARAMETERS["topp"]) + "; ocp: "
                        + ", ".join(SWEEP_PARAMETERS["ocp"]))
    p.add_argument("--values", type=_numbers("--values"), default=None, metavar="V1,V2,...",
                   help="the values, comma-separated; or --range with --samples")
    p.add_argument("--range", type=_numbers("--range", 2), default=None, metavar="LOW,HIGH",
                   help="--samples values spaced evenly from LOW to HIGH")
    p.add_argument("--samples", type=integer("--samples", minimum=1), default=None, metavar="N",
                   help="number of values on --range")
    p.add_argument("--seed", type=integer("--seed", minimum=0), default=0, metavar="K",
                   help="recorded with each case (TOPP and OCP solves are deterministic; default: %(default)s)")
    p.add_argument("--path", choices=TOPP_PATHS, default=None, help="topp: path (default: eight)")
    p.add_argument("--model", choices=("point-mass", "motorcycle"), default=None,
                   help="topp: vehicle limits (default: point-mass)")
    p.add_argument("--grid", type=integer("--grid", minimum=2), default=None, metavar="N",
                   help="topp: stages (default: 400)")
    p.add_argument("--mu", type=positive("--mu"), default=None, metavar="MU",
                   help="topp: friction coefficient or factor when it is not swept (default: 1)")
    p.add_argument("--maneuver", choices=MANEUVERS, default=None, help="ocp: maneuver (default: eight-laptime)")
    p.add_argument("-N", type=integer("-N", minimum=4), default=None, help="ocp: mesh intervals (default: 40)")
    p.add_argument("--max-iter", type=integer("--max-iter", minimum=1), default=None, metavar="N",
                   help="ocp: solver iteration limit (default: 2000)")
    _add_engine_arguments(p)
    add_out(p, None, "results/campaign-sweep")

    p = sub.add_parser("doa", help="DOA sampling split into chunks of initial states",
                       description="Draws --samples initial states uniformly in the system's analysis box (chunk i "
                                   "from default_rng([K, i])), simulates each chunk as one case and assembles the "
                                   "region: converged fraction with its exact binomial 95% interval, area, "
                                   "region.json. motorcycle-eic and motorcycle-nmpc: the moving motorcycle's "
                                   "closed loop, initial (roll deg, roll rate deg/s), one 5 s run per sample.")
    p.add_argument("--system", choices=DOA_SYSTEMS, required=True, help="closed loop")
    p.add_argument("--samples", type=integer("--samples", minimum=1), required=True, metavar="N",
                   help="initial states in all")
    p.add_argument("--seed", type=integer("--seed", minimum=0), default=0, metavar="K",
                   help="campaign seed (default: %(default)s)")
    p.add_argument("--t-final", type=positive("--t-final", "s"), default=None, metavar="S",
                   help="horizon of each simulation, s (default: the system's, as singletrack doa --method sampling)")
    p.add_argument("--chunk", type=integer("--chunk", minimum=1), default=None, metavar="C",
                   help="initial states per case (default: 256; 8 for the motorcycle)")
    p.add_argument("--speed", type=positive("--speed", "m/s"), default=None, metavar="M_PER_S",
                   help="motorcycle-eic/-nmpc: straight-running speed, m/s (default: 12; the model's valid range "
                        "is checked)")
    _add_engine_arguments(p)
    add_out(p, None, "results/campaign-doa")
    return parser


def run(args) -> int:
    """Run the campaign of ``args.campaign``, print its outcome; exit status 0."""
    if args.campaign == "sweep":
        return _run_sweep(args)
    if args.campaign == "doa":
        return _run_doa(args)
    return _run_robustness(args)


def _engine(args) -> dict:
    return {"workers": args.workers, "scheduler": args.scheduler, "resume": args.resume,
            "progress": not args.no_progress, "connect_timeout_s": args.connect_timeout}


def _tail(s: dict, result, out, t0: float) -> str:
    return (f"{s['cases_done']}/{s['cases_total']} cases recorded ({s['cases_failed']} failed, {result.ran} run now) "
            f"on {s['workers']} workers in {time.perf_counter() - t0:.0f} s; wrote {out}/records.sqlite, summary.json")


def _run_sweep(args) -> int:
    """`singletrack.analysis.campaign.sweep.run_sweep`; prints one line per value."""
    from singletrack.errors import ConfigError

    if args.parameter not in SWEEP_PARAMETERS[args.kind]:
        raise ConfigError(f"--parameter = {args.parameter!r} with --kind {args.kind}; accepted: "
                          f"{', '.join(SWEEP_PARAMETERS[args.kind])}")
    given = {"topp": ("path", "model", "grid", "mu"), "ocp": ("maneuver", "N", "max_iter")}
    for kind, names in given.items():
        for n in names:
            if kind != args.kind and getattr(args, n) is not None:
                option = "-N" if n == "N" else "--" + n.replace("_", "-")
                raise ConfigError(f"{option} = {getattr(args, n)!r} with --kind {args.kind}: it is a setting of "
                                  f"--kind {kind}; accepted: one of the two")
    if args.values is not None and (args.range is not None or args.samples is not None):
        raise ConfigError("--values with --range/--samples: accepted: either --values, or --range with --samples")
    if args.values is None and (args.range is None or args.samples is None):
        raise ConfigError("no values: accepted: --values V1,V2,... or --range LOW,HIGH with --samples N")
    from singletrack.analysis.campaign.sweep import run_sweep, sweep_values

    values = sweep_values(args.values, args.range, args.samples)
    out = args.out or Path("results") / "campaign-sweep"
    fixed = {n: getattr(args, n) for n in given[args.kind] if n != args.parameter}
    t0 = time.perf_counter()
    result = run_sweep(args.kind, args.parameter, values, out, seed=args.seed, **_engine(args), **fixed)
    s = result.summary
    for row in s["sweep"]["points"]:
        lap = f"{row['lap_time_s']:.4f} s" if row["lap_time_s"] is not None else "-"
        print(f"{args.parameter} = {row['value']:g}: {row['status']}, lap time {lap}")
    print(_tail(s, result, out, t0))
    return 0


def _run_doa(args) -> int:
    """`singletrack.analysis.campaign.doa.run_doa_campaign`, then `assemble_region` into ``region.json``."""
    from singletrack.analysis.campaign.doa import assemble_region, run_doa_campaign
    from singletrack.analysis.io import save_json
    from singletrack.errors import ConfigError

    system = args.system
    if args.speed is not None:
        if not system.startswith("motorcycle-"):
            raise ConfigError(f"--speed with --system {system}; accepted: only with motorcycle-eic, motorcycle-nmpc")
        from singletrack.analysis.campaign.doa import DOA_SYSTEMS, motorcycle_doa_system, register_doa_system

        entry = motorcycle_doa_system(system.removeprefix("motorcycle-"), args.speed)
        if entry.name not in DOA_SYSTEMS:
            register_doa_system(entry)
        system = entry.name
    out = args.out or Path("results") / "campaign-doa"
    t0 = time.perf_counter()
    result = run_doa_campaign(system, args.samples, args.seed, out, chunk=args.chunk, t_final=args.t_final,
                              **_engine(args))
    s = result.summary
    region = assemble_region(out)
    st = region.statistics
    save_json({"system": system, "method": "sampling (campaign)", "area": region.area,
               "samples": [list(map(float, b)) for b in region.boundary], "statistics": st}, out / "region.json")
    ci = st["fraction_ci95"]
    print(f"{system}: {st['n_converged']}/{st['n_samples']} initial states converged "
          f"({100 * st['fraction']:.1f}%, 95% CI {100 * ci[0]:.1f}-{100 * ci[1]:.1f}%), area {region.area:.4g} "
          f"(95% CI {st['area_ci95'][0]:.4g}-{st['area_ci95'][1]:.4g})")
    print(_tail(s, result, out, t0) + ", region.json")
    return 0


def _run_robustness(args) -> int:
    """`singletrack.analysis.campaign.run_robustness`; prints the success rates."""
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
    print(_tail(s, result, out, t0))
    return 0
