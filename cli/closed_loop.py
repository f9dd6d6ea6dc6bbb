"""``singletrack closed-loop``: a Ch.2 scenario with the EIC or velocity-field controller."""

from __future__ import annotations

import sys
from pathlib import Path

from singletrack.cli import limits as lim
from singletrack.cli.arguments import add_out, finite, integer, nonnegative, positive

NAME = "closed-loop"
HELP = "run a Ch.2 scenario with the EIC or velocity-field controller"
DESCRIPTION = ("The dissertation's Ch.2 simulation scenarios (section 2.5.3, 2.6.3); writes trajectory.nc, figures "
               "and metrics.json.")
#: The keys of `singletrack.analysis.scenarios.SCENARIOS`.
SCENARIOS = ("general", "eight-tracking", "eight-path", "agile-eight")
CONTROLLERS = ("eic", "velocity-field")
VARIANTS = ("text", "augmented")
#: Scenarios whose default controller is the EIC (`singletrack.analysis.scenarios.SCENARIOS`).
EIC_SCENARIOS = ("general", "eight-tracking")


def add_arguments(parser):
    """The options of ``singletrack closed-loop``; returns ``parser``."""
    parser.add_argument("--scenario", required=True, choices=SCENARIOS)
    parser.add_argument("--controller", choices=CONTROLLERS, default=None,
                        help="default: eic for general/eight-tracking, velocity-field for eight-path/agile-eight")
    parser.add_argument("--variant", choices=VARIANTS, default="text",
                        help="velocity field as printed, or with our feed-forward and error scaling "
                             "(velocity-field only)")
    parser.add_argument("--v0", type=nonnegative("--v0", "m/s", lim.MAX_SPEED), default=None,
                        metavar="M_PER_S", help=f"initial speed, at most {lim.MAX_SPEED:g} m/s (default: the "
                                                "scenario's; 0 = the reference speed at its start)")
    parser.add_argument("--beta2", type=finite("--beta2"), default=None, help="self-pacing parameter beta_2 of (2.64)")
    parser.add_argument("--t-final", type=positive("--t-final", "s", lim.MAX_TIME), default=None,
                        metavar="S", help=f"simulated time, s, at most {lim.MAX_TIME:g}")
    parser.add_argument("--seed", type=integer("--seed", 0, lim.MAX_SEED), default=0,
                        help="noise seed (default: %(default)s)")
    add_out(parser, None, "results/closed-loop/SCENARIO")
    return parser


def run(args) -> int:
    """Run the scenario (`singletrack.analysis.scenarios.run_scenario`), print its metrics; exit status 0."""
    from singletrack.errors import ConfigError

    controller = args.controller or ("eic" if args.scenario in EIC_SCENARIOS else "velocity-field")
    if args.variant != "text" and controller != "velocity-field":
        raise ConfigError(f"--variant = {args.variant!r} with --controller = {controller!r}: the variant is of the "
                          "velocity field; accepted: --variant with --controller velocity-field")
    from singletrack.analysis.scenarios import run_scenario
    from singletrack.errors import SolverError

    out = args.out = args.out or Path("results") / "closed-loop" / args.scenario
    progress = sys.stderr.isatty() and not getattr(args, "quiet", False)
    try:
        result = run_scenario(args.scenario, args.controller, out=out, seed=args.seed, t_final=args.t_final,
                              beta_2=args.beta2, v0=args.v0, variant=args.variant, progress=progress)
    except SolverError as exc:
        if args.v0 is None or "steady_turn" not in str(exc):
            raise
        raise ConfigError(f"--v0 = {args.v0!r} m/s: no steady turn on the scenario's reference at this speed "
                          f"({exc}); accepted: a lower speed") from None
    m = result.metrics
    lap = "no lap" if m["lap_time_s"] is None else f"lap {m['lap_time_s']:.1f} s"
    print(f"{args.scenario} ({result.controller}): {m['termination']} at t = {m['t_end_s']:.2f} s; "
          f"position error rms {m['rms_position_error_m']:.2f} m, max {m['max_position_error_m']:.2f} m; "
          f"max roll {m['max_roll_deg']:.1f} deg; {lap}; wall {m['wall_time_s']:.1f} s; wrote {out}/")
    return 0
