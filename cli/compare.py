"""``singletrack compare``: NMPC vs EIC vs velocity field on the eight scenarios, with a robustness set."""

from __future__ import annotations

import time
from pathlib import Path

from singletrack.cli import limits as lim
from singletrack.cli.arguments import add_out, integer, positive

NAME = "compare"
HELP = "NMPC vs EIC vs velocity field, side by side, with a robustness set"
DESCRIPTION = ("Runs every controller on the same plant, noise, start and actuator limits; writes report.md, "
               "overlay figures and comparison.json.")
#: `singletrack.analysis.compare.COMPARE_SCENARIOS` and `CONTROLLERS` (copied: --help imports no numerics).
SCENARIOS = ("eight-tracking", "eight-path", "agile-eight")
#: `singletrack.analysis.compare.optimal.OPTIMAL_SCENARIOS` (issue 19: the lap-tracking NMPC on OCP references).
OPTIMAL_SCENARIOS = ("agile-eight-optimal", "eight-optimal", "eight-path-launch")
CONTROLLERS = ("nmpc", "eic", "velocity-field")
#: `singletrack.analysis.compare.EXTRA_CONTROLLERS`: run only when named.
EXTRA_CONTROLLERS = ("nmpc-multistage",)


def add_arguments(parser):
    """The options of ``singletrack compare``; returns ``parser``."""
    parser.add_argument("--scenario", default="all", choices=(*SCENARIOS, *OPTIMAL_SCENARIOS, "all"),
                        help="scenario, or all three (default: %(default)s; with --quick: eight-tracking)")
    parser.add_argument("--quick", action="store_true",
                        help="demo size: one scenario, one lap (49.7 s) per nominal run, 4 robustness cases "
                             "of 6 s, NMPC horizon 20 (about 2 minutes)")
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS),
                        choices=(*CONTROLLERS, *EXTRA_CONTROLLERS),
                        help="controllers to compare (default: the first three; nmpc-multistage only when named)")
    parser.add_argument("--no-robustness", action="store_true", help="skip the robustness set")
    parser.add_argument("--t-final", type=positive("--t-final", "s", lim.MAX_TIME), default=None, metavar="S",
                        help=f"simulated time of the nominal runs, s, at most {lim.MAX_TIME:g} (default: the "
                             "scenario's, one lap of 49.7 s with --quick)")
    parser.add_argument("--robustness-t-final", type=positive("--robustness-t-final", "s", lim.MAX_TIME),
                        default=None, metavar="S",
                        help=f"simulated time of the robustness runs, s, at most {lim.MAX_TIME:g}; not with "
                             "--no-robustness (default: one reference period, at most the nominal time; 6 s with "
                             "--quick)")
    parser.add_argument("--max-run-wall", type=positive("--max-run-wall", "s", lim.MAX_WALL), default=None,
                        metavar="S", help=f"wall-clock budget per run, s, at most {lim.MAX_WALL:g}; a run past it "
                                          "is stopped and counted as failed")
    parser.add_argument("--tire-set", default="table-2-1", choices=("table-2-1", "road"),
                        help="tire gains of the plant and of every controller's model: as printed or scaled to a "
                             "road tyre's peak 1.2 (TRL PPR496) (default: %(default)s)")
    parser.add_argument("--seed", type=integer("--seed", 0, lim.MAX_SEED), default=0,
                        help="noise seed of every run (default: %(default)s)")
    parser.add_argument("--workers", type=integer("--workers", 1), default=1, metavar="W",
                        help="runs in parallel on a dask LocalCluster of W single-thread processes, same results "
                             "run for run (default 1: one after another in this process)")
    add_out(parser, None, "results/compare, results/demo with --quick")
    return parser


def run(args) -> int:
    """Run the comparison (`singletrack.analysis.compare.run_compare`), print the outcomes; exit status 0."""
    from dataclasses import replace

    from singletrack.errors import ConfigError

    if args.no_robustness and args.robustness_t_final is not None:
        raise ConfigError(f"--robustness-t-final = {args.robustness_t_final!r} s with --no-robustness: there are no "
                          "robustness runs; accepted: one of the two")

    from singletrack.analysis.compare import CompareOptions, quick_options, run_compare
    from singletrack.analysis.compare_report import summary_lines

    out = args.out = args.out or Path("results") / ("demo" if args.quick else "compare")
    t0 = time.perf_counter()
    options = quick_options() if args.quick else CompareOptions()
    options = replace(options, t_final=args.t_final if args.t_final is not None else options.t_final,
                      robustness_t_final=args.robustness_t_final, tire_set=args.tire_set,
                      max_run_wall_s=args.max_run_wall if args.max_run_wall is not None else options.max_run_wall_s)
    data = run_compare(args.scenario, out, quick=args.quick, seed=args.seed, controllers=tuple(args.controllers),
                       robustness=not args.no_robustness, options=options, workers=args.workers)
    if args.scenario in OPTIMAL_SCENARIOS:
        print((out / "report.md").read_text().splitlines()[2])
        print(f"wrote {out}/report.md and comparison.json in {time.perf_counter() - t0:.0f} s")
        return 0
    for line in summary_lines(data, args.controllers):
        print(line)
    print(f"wrote {out}/report.md and comparison.json in {time.perf_counter() - t0:.0f} s")
    return 0
