"""``singletrack maneuver``: minimum-time maneuver OCPs of the Ch.2 motorcycle (direct collocation)."""

from __future__ import annotations

from pathlib import Path

from singletrack.cli import limits as lim
from singletrack.cli.arguments import integer, positive

NAME = "maneuver"
HELP = "minimum-time maneuver OCP of the Ch.2 motorcycle"
DESCRIPTION = ("Direct-collocation minimum-time maneuvers; writes solution.nc, figures and result.json. "
               "Exit status 0 when the OCP solved, 1 otherwise.")
#: `singletrack.ocp.maneuvers.MANEUVERS` and `singletrack.analysis.maneuver_report.GUESSES`, and below the
#: defaults of `ManeuverOptions` (copied: --help imports no numerics; tests/test_cli.py checks the copies).
MANEUVERS = ("agile-eight-laptime", "eight-laptime", "lane-change")
GUESSES = ("kinematic", "topp", "nmpc")
#: `singletrack.models.tires.sets.TIRE_SETS` (copied).
TIRE_SETS = ("table-2-1", "road")
DEFAULTS = {"N": 40, "degree": 3, "corridor": 1.5, "max_iter": 2000, "solver": "ipopt", "transcription": "radau",
            "formulation": "spatial", "tire": "coupled_smooth", "guess": "kinematic"}
#: Arguments that are fields of `ManeuverOptions` (``refine`` is ``not --no-refine``).
OPTION_FIELDS = ("N", "solver", "transcription", "degree", "corridor", "max_iter", "formulation", "tire", "tire_set")


def add_arguments(parser):
    """The options of ``singletrack maneuver``; returns ``parser``."""
    d = DEFAULTS
    parser.add_argument("name", choices=MANEUVERS, nargs="?", default=None,
                        help="maneuver of the catalogue; omitted with --path-file")
    parser.add_argument("--path-file", type=Path, default=None, metavar="CSV",
                        help="minimum-time flying lap on a closed path of your own: a CSV of x, y waypoints in m whose "
                             "last row repeats the first, fitted by a C4 periodic quintic spline; not with a maneuver "
                             "name, --guess nmpc or --baseline (the lap OCP is periodic: open paths are refused)")
    parser.add_argument("--out", default=None, help="directory for solution.nc, figures, result.json")
    parser.add_argument("--solver", default=d["solver"], choices=("ipopt", "fatrop", "sqpmethod"))
    parser.add_argument("--transcription", default=d["transcription"],
                        choices=("radau", "hermite-simpson", "multiple-shooting"))
    parser.add_argument("-N", type=integer("-N", 4, lim.MAX_MESH), default=d["N"],
                        help=f"mesh intervals, 4 to {lim.MAX_MESH}")
    parser.add_argument("--degree", type=integer("--degree", 1, lim.MAX_DEGREE), default=None,
                        help=f"Radau degree, 1 to {lim.MAX_DEGREE} (default {d['degree']}); --transcription radau only")
    parser.add_argument("--corridor", type=positive("--corridor", "m", lim.MAX_CORRIDOR), default=None,
                        help=f"half width w of the laps' corridor, m, at most {lim.MAX_CORRIDOR:g} (default "
                             f"{d['corridor']:g}); not with lane-change (its cones are fixed)")
    parser.add_argument("--max-iter", type=integer("--max-iter", 1, lim.MAX_ITER), default=d["max_iter"],
                        help=f"solver iterations, 1 to {lim.MAX_ITER}")
    parser.add_argument("--no-refine", action="store_true", help="no automatic mesh refinement")
    parser.add_argument("--formulation", default=None, choices=("spatial", "time"),
                        help="independent variable of the laps: the curve parameter (curvilinear coordinates) "
                             f"or time (free final time); default {d['formulation']}; not with lane-change (always "
                             "in time)")
    parser.add_argument("--tire", default=d["tire"], choices=("coupled_smooth", "smooth"),
                        help="tire law of the OCP: smooth coupled (2.61)-(2.62) or smooth Table 2.1 (2.28)-(2.30)")
    parser.add_argument("--tire-set", default="table-2-1", choices=TIRE_SETS,
                        help="tire gains: Table 2.1's and Sec. 2.6.1's as printed (peaks 2.6-2.8 and 1.57-1.65) or "
                             "scaled to a road tyre's peak 1.2 (TRL PPR496); road not with --guess nmpc or "
                             "--baseline (default: %(default)s)")
    parser.add_argument("--baseline", action="store_true",
                        help="also simulate the feedback baseline (velocity field; NMPC on agile-eight, ~30-60 s)")
    parser.add_argument("--guess", default=d["guess"], choices=GUESSES,
                        help="initial guess: constant speed, point-mass TOPP profile, or a closed-loop lap of the "
                             "path-following NMPC (laptime maneuvers; ~30-60 s of simulation)")
    parser.add_argument("--guess-noise", default=None, choices=("dissertation", "none"),
                        help="measurement noise of the NMPC lap of --guess nmpc (Sec. 2.6.3, seed 0, or none; default: "
                             "dissertation); only with --guess nmpc")
    parser.add_argument("--nmpc-slip-max", type=positive("--nmpc-slip-max", "", 0.999), default=None,
                        help="slip-ratio limit |lambda_fs|, |lambda_rs| < 1 (a locked wheel) of that NMPC (default "
                             "NMPCLimits: 0.1; 0.03 keeps the plant's normal loads positive on agile-eight); only "
                             "with --guess nmpc")
    return parser


def run(args) -> int:
    """Solve and report the maneuver (`singletrack.analysis.maneuver_report.solve_maneuver`).

    Exit status 0 when the OCP solved, 1 otherwise.
    """
    from singletrack.errors import ConfigError

    name = _lap_name(args, ConfigError)
    _ignored_in_combination(args, name, ConfigError)
    for option, value in (("--guess-noise", args.guess_noise), ("--nmpc-slip-max", args.nmpc_slip_max)):
        if value is not None and args.guess != "nmpc":
            raise ConfigError(f"{option} = {value!r} with --guess = {args.guess!r}: it sets the NMPC lap of --guess "
                              "nmpc; accepted: --guess nmpc")
    if args.tire_set != "table-2-1":
        for option, on in (("--guess nmpc", args.guess == "nmpc"), ("--baseline", args.baseline)):
            if on:
                raise ConfigError(f"--tire-set = {args.tire_set!r} with {option}: the feedback lap runs Table "
                                  "2.1's tires; accepted: --tire-set table-2-1 or no " + option.split()[0])
    from singletrack.analysis.maneuver_report import solve_maneuver
    from singletrack.cli.progress import iteration_line
    from singletrack.ocp.maneuvers import ManeuverOptions

    options = ManeuverOptions(refine=not args.no_refine, **{k: getattr(args, k) for k in OPTION_FIELDS},
                              path_file=None if args.path_file is None else str(args.path_file))
    with iteration_line(NAME, getattr(args, "quiet", False)) as progress:
        res, summary = solve_maneuver(name, options, guess=args.guess, out=args.out, baseline=args.baseline,
                                      guess_noise=args.guess_noise != "none", nmpc_slip_max=args.nmpc_slip_max,
                                      log=print, progress=progress)
    where = "" if args.path_file is None else f" on {str(args.path_file)!r}"
    print(f"{name}{where} (tire set {summary['tire_set']}): {res.status_text} ({summary['message']}), "
          f"T = {summary['final_time_s']:.4f} s, "
          f"{summary['iterations']} iterations, {summary['solve_time_s']:.2f} s solve, "
          f"verify position error {summary['verify_max_position_error_m']:.2e} m, "
          f"roll {summary['verify_max_roll_error_deg']:.2e} deg{_baseline_text(summary)}")
    return 0 if res.success else 1


def _baseline_text(summary: dict) -> str:
    """``; baseline T s (controller)`` when a baseline ran, its outcome when it did not finish, else nothing."""
    if summary.get("baseline_controller") is None:
        return ""
    t = summary.get("baseline_time_s")
    lap = f"{t:.4f} s" if isinstance(t, (int, float)) else "no lap"
    return f"; baseline {lap} ({summary['baseline_controller']})"


def _lap_name(args, ConfigError) -> str:
    """The maneuver's name: ``args.name``, or the path-file lap's after its file is checked (before any work)."""
    if args.path_file is None:
        if args.name is None:
            raise ConfigError(f"no maneuver; accepted: a name ({', '.join(MANEUVERS)}) or --path-file CSV")
        return args.name
    file = str(args.path_file)
    if args.name is not None:
        raise ConfigError(f"--path-file = {file!r} with maneuver {args.name!r}: one curve only; accepted: one of the "
                          "two")
    for option, on in (("--guess nmpc", args.guess == "nmpc"), ("--baseline", args.baseline)):
        if on:
            raise ConfigError(f"{option} with --path-file = {file!r}: the feedback laps run on the catalogue's "
                              f"curves; accepted: --path-file without {option.split()[0]}")
    from singletrack.ocp.maneuvers.laps import PATH_FILE_LAP, lap_reference
    from singletrack.ocp.maneuvers.options import ManeuverOptions

    try:  # a bad or open file is refused before any work, naming its row
        lap_reference(PATH_FILE_LAP, ManeuverOptions(path_file=file))
    except ConfigError as exc:
        raise ConfigError(f"--path-file: {exc}") from None
    return PATH_FILE_LAP


def _ignored_in_combination(args, name: str, ConfigError) -> None:
    """Refuse an option the run would ignore, naming both; then fill the defaults left as None."""
    if name == "lane-change":
        for option, value in (("--corridor", args.corridor), ("--formulation", args.formulation),
                              ("--guess", "topp" if args.guess == "topp" else None)):
            if value is not None:
                raise ConfigError(f"{option} = {value!r} with lane-change: the lane change has fixed cones, is solved "
                                  "in time from its own guess; accepted: a lap maneuver or no " + option)
    if args.degree is not None and args.transcription != "radau":
        raise ConfigError(f"--degree = {args.degree!r} with --transcription = {args.transcription!r}: the degree is "
                          "Radau's; accepted: --transcription radau or no --degree")
    for key in ("degree", "corridor", "formulation"):
        if getattr(args, key) is None:
            setattr(args, key, DEFAULTS[key])
