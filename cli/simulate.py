"""``singletrack simulate``: steer-step entry into a steady turn of the Ch.2 motorcycle (the demo)."""

from __future__ import annotations

import math
import sys
import time

from singletrack.cli import limits as lim
from singletrack.cli.arguments import add_out, finite, integer, nonnegative, positive

NAME = "simulate"
HELP = "steer-step entry into a steady turn (Ch.2 motorcycle)"
DESCRIPTION = ("Run from straight running into a steady turn: the steering variable sigma = l/R ramps to "
               "--steer-step; the feed-forward is the family of steady turns, stabilized in roll unless "
               "--no-stabilize.")
#: Tire laws of the plant (`singletrack.models.ch2_motorcycle.MotorcycleOptions.tire`, less "none").
TIRES = ("piecewise", "smooth", "coupled", "coupled_smooth")


def add_arguments(parser):
    """The options of ``singletrack simulate``; returns ``parser``."""
    parser.add_argument("--model", choices=["motorcycle"], default="motorcycle",
                        help="plant model (default: %(default)s)")
    parser.add_argument("--tire", choices=TIRES, default="piecewise",
                        help="tire law of the plant (default: %(default)s)")
    parser.add_argument("--steer-step", type=finite("--steer-step"), default=0.05, metavar="SIGMA",
                        help="final sigma = l/R, |SIGMA| < 0.6 (default: %(default)s, R = 27 m)")
    parser.add_argument("--speed", type=positive("--speed", "m/s", lim.MAX_SPEED), default=12.0,
                        metavar="M_PER_S", help=f"running speed v_rx, m/s, at most {lim.MAX_SPEED:g} (straight running "
                                                "exists to 84.5 m/s; a steady turn at --steer-step needs less; "
                                                "default: %(default)s)")
    parser.add_argument("--t-final", type=positive("--t-final", "s", lim.MAX_TIME), default=18.0, metavar="S",
                        help=f"simulated time, s, at most {lim.MAX_TIME:g} and {lim.MAX_STEPS} steps of --dt "
                             "(default: %(default)s)")
    parser.add_argument("--t-step", type=nonnegative("--t-step", "s", lim.MAX_TIME), default=None, metavar="S",
                        help="start of the steer ramp, s; when given, before --t-final (default: 1)")
    parser.add_argument("--ramp", type=positive("--ramp", "s", lim.MAX_TIME), default=1.0, metavar="S",
                        help="steer ramp duration, s")
    parser.add_argument("--dt", type=positive("--dt", "s", 0.1), default=0.005, metavar="S",
                        help="plant step, s, at most 0.1 (5 default control periods)")
    parser.add_argument("--control-period", type=positive("--control-period", "s", 1.0), default=0.02, metavar="S",
                        help="sample-and-hold period, s, at most 1 (default: %(default)s = 50 Hz)")
    parser.add_argument("--no-stabilize", action="store_true",
                        help="pure open-loop feed-forward (the motorcycle capsizes: roll is unstable)")
    parser.add_argument("--noise", action="store_true", help="add the measurement noise of section 2.6.3")
    parser.add_argument("--seed", type=integer("--seed", 0, lim.MAX_SEED), default=0,
                        help="noise seed (default: %(default)s)")
    add_out(parser, "results/simulate")
    return parser


def check(args) -> None:
    """The checks across options, before any import of numerics: raises `ConfigError` naming both options."""
    from singletrack.errors import ConfigError

    steps = args.t_final / args.dt
    if steps > lim.MAX_STEPS:
        raise ConfigError(f"--t-final / --dt = {args.t_final!r} s / {args.dt!r} s = {steps:.3g} steps; "
                          f"accepted: at most {lim.MAX_STEPS} (memory of the trajectory)")
    if args.t_step is not None and args.t_step >= args.t_final:
        raise ConfigError(f"--t-step = {args.t_step!r} s with --t-final = {args.t_final!r} s: the steer ramp would "
                          "never start; accepted: --t-step < --t-final")
    if args.control_period > args.t_final:
        raise ConfigError(f"--control-period = {args.control_period!r} s with --t-final = {args.t_final!r} s; "
                          "accepted: --control-period <= --t-final")


def run(args) -> int:
    """Simulate, write ``simulation.nc``, three figures and ``summary.json``, print one line; exit status 0."""
    check(args)
    import numpy as np

    from singletrack.analysis.io import save_dataset, save_json
    from singletrack.analysis.plots import plot_timeseries, plot_xy
    from singletrack.errors import ConfigError, SolverError
    from singletrack.models import IntegratorOptions, motorcycle
    from singletrack.mpc import MeasurementNoise, SteerStepController, SteerStepOptions, simulate
    from singletrack.mpc.simulation import roll_limit

    out = args.out
    ratio = args.control_period / args.dt
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(f"--control-period = {args.control_period!r} s; accepted: a multiple of --dt = {args.dt!r} s")
    t_start = time.perf_counter()
    plant = motorcycle(tire=args.tire)
    t_step = 1.0 if args.t_step is None else args.t_step
    options = SteerStepOptions(v_rx=args.speed, sigma_step=args.steer_step, t_step=t_step,
                               ramp_time=args.ramp, stabilize=not args.no_stabilize)
    try:
        controller = SteerStepController(plant, options)
    except SolverError as exc:  # no steady turn of the family at this speed (lateral load beyond the tires)
        raise ConfigError(f"--speed = {args.speed!r} m/s with --steer-step = {args.steer_step!r}: no steady turn "
                          f"({exc}); accepted: a lower speed or a smaller steer step") from None
    x0 = controller.turns[0].state
    noise = MeasurementNoise.dissertation(plant) if args.noise else None
    progress = sys.stderr.isatty() and not getattr(args, "quiet", False)
    ds = simulate(plant, controller, x0, args.t_final, args.dt, control_period=args.control_period, noise=noise,
                  seed=args.seed, integrator=IntegratorOptions(method="rk4", substeps=2), progress=progress,
                  stop_when=roll_limit(plant, 60.0))
    wall = time.perf_counter() - t_start
    final = controller.turns[-1]
    phi_end = float(ds["phi_b"].values[-1])
    radius = plant.p_default[plant.p.index("l")] / args.steer_step if args.steer_step else math.inf
    summary = {
        "command": "simulate",
        "model": plant.name,
        "speed_m_s": args.speed,
        "steer_step_sigma": args.steer_step,
        "turn_radius_m": radius,
        "stabilized": not args.no_stabilize,
        "noise": bool(args.noise),
        "t_final_s": float(ds["time"].values[-1]),
        "termination": str(ds.attrs.get("termination", "")),
        "steady_turn_roll_deg": math.degrees(final.phi_b),
        "steady_turn_side_slip_m_s": final.v_ry,
        "final_roll_deg": math.degrees(phi_end),
        "final_steer_angle_deg": math.degrees(float(ds["phi_s"].values[-1])),
        "max_abs_roll_deg": math.degrees(float(np.abs(ds["phi_b"].values).max())),
        "max_abs_rear_slip_angle_deg": math.degrees(float(np.abs(ds["gamma_r"].values).max())),
        "max_abs_front_slip_angle_deg": math.degrees(float(np.abs(ds["gamma_f"].values).max())),
        "min_front_load_N": float(ds["F_fz"].values.min()),
        "wall_time_s": wall,
    }
    out.mkdir(parents=True, exist_ok=True)
    save_dataset(ds, out / "simulation.nc")
    title = (f"Steer step sigma={args.steer_step:g} at {args.speed:g} m/s "
             f"({'stabilized' if options.stabilize else 'open loop'}, {args.tire} tires)")
    plot_xy(ds, out / "trajectory.png", title=title, y_down=True)
    plot_timeseries(ds, ["phi_b", "phi_s", "sigma", "v_rx", "v_ry"], out / "states.png", title=title)
    plot_timeseries(ds, ["gamma_f", "gamma_r", "lambda_rs", "F_fz", "F_rz"], out / "tires.png", title=title)
    save_json(summary, out / "summary.json")
    print(f"{title}: {summary['termination']} at t = {summary['t_final_s']:.2f} s; "
          f"roll {summary['final_roll_deg']:.2f} deg (steady turn {summary['steady_turn_roll_deg']:.2f} deg); "
          f"wrote {out}/ (simulation.nc, trajectory.png, states.png, tires.png, summary.json) in {wall:.1f} s")
    return 0
