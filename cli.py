"""Command-line interface: ``singletrack COMMAND ...`` (also ``python -m singletrack``).

Commands
--------
simulate     steer-step entry into a steady turn of the Ch.2 motorcycle (the demo)
closed-loop  the Ch.2 scenarios with the EIC and velocity-field controllers
compare      NMPC vs EIC vs velocity field on the eight scenarios, with a robustness set
topp         time-optimal speed profile along a path (reachability, SOCP, toppra)
contact      Ch.4 tire-road contact: stick-slip maps and stresses
maneuver     minimum-time maneuver OCPs (direct collocation)
estimate     Ch.5 rider-bicycle pose estimation (EKF vs strapdown) on synthetic rides
doa          domains of attraction of the balance controllers (analytic, sampling, SOS, reachability)
params     print a parameter set with units and sources
whipple    eigenvalues and critical speeds of the Meijaard 2007 benchmark bicycle

Every command that produces results takes ``--out DIR`` (default ``results/<command>``)
and writes its data as NetCDF, its figures as PNG and a ``summary.json``.
Bad arguments print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from singletrack.errors import SingletrackError

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line, exit status 2, no usage dump."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"singletrack: error: {message} (see --help)\n")


def _positive(kind: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{kind} must be a number, got {text!r}") from None
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"{kind} must be finite and > 0, got {text!r}")
        return value

    return parse


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``singletrack`` command."""
    parser = _Parser(prog="singletrack", description=__doc__.split("\n\n")[0],
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    sim = sub.add_parser("simulate", help="steer-step entry into a steady turn (Ch.2 motorcycle)",
                         description="Run from straight running into a steady turn: the steering variable "
                                     "sigma = l/R ramps to --steer-step; the feed-forward is the family of "
                                     "steady turns, stabilized in roll unless --no-stabilize.")
    sim.add_argument("--model", choices=["motorcycle"], default="motorcycle", help="plant model (default: %(default)s)")
    sim.add_argument("--tire", choices=["piecewise", "smooth", "coupled", "coupled_smooth"], default="piecewise",
                     help="tire law of the plant (default: %(default)s)")
    sim.add_argument("--steer-step", type=_finite, default=0.05, metavar="SIGMA",
                     help="final sigma = l/R, |SIGMA| < 0.6 (default: %(default)s, R = 27 m)")
    sim.add_argument("--speed", type=_positive("--speed"), default=12.0, metavar="M_PER_S",
                     help="running speed v_rx, m/s (default: %(default)s)")
    sim.add_argument("--t-final", type=_positive("--t-final"), default=18.0, metavar="S",
                     help="simulated time, s (default: %(default)s)")
    sim.add_argument("--t-step", type=_finite, default=1.0, metavar="S", help="start of the steer ramp, s")
    sim.add_argument("--ramp", type=_positive("--ramp"), default=1.0, metavar="S", help="steer ramp duration, s")
    sim.add_argument("--dt", type=_positive("--dt"), default=0.005, metavar="S", help="plant step, s")
    sim.add_argument("--control-period", type=_positive("--control-period"), default=0.02, metavar="S",
                     help="sample-and-hold period, s (default: %(default)s = 50 Hz)")
    sim.add_argument("--no-stabilize", action="store_true",
                     help="pure open-loop feed-forward (the motorcycle capsizes: roll is unstable)")
    sim.add_argument("--noise", action="store_true", help="add the measurement noise of section 2.6.3")
    sim.add_argument("--seed", type=int, default=0, help="noise seed (default: %(default)s)")
    sim.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder (default: results/simulate)")

    cl = sub.add_parser("closed-loop", help="run a Ch.2 scenario with the EIC or velocity-field controller",
                        description="The dissertation's Ch.2 simulation scenarios (section 2.5.3, 2.6.3); "
                                    "writes trajectory.nc, figures and metrics.json.")
    cl.add_argument("--scenario", required=True, choices=["general", "eight-tracking", "eight-path", "agile-eight"])
    cl.add_argument("--controller", choices=["eic", "velocity-field"], default=None,
                    help="default: eic for general/eight-tracking, velocity-field for eight-path/agile-eight")
    cl.add_argument("--variant", choices=["text", "augmented"], default="text",
                    help="velocity field as printed, or with our feed-forward and error scaling")
    cl.add_argument("--v0", type=_finite, default=None, metavar="M_PER_S",
                    help="initial speed (default: the scenario's; 0 = the reference speed at its start)")
    cl.add_argument("--beta2", type=_finite, default=None, help="self-pacing parameter beta_2 of (2.64)")
    cl.add_argument("--t-final", type=_positive("--t-final"), default=None, metavar="S", help="simulated time, s")
    cl.add_argument("--seed", type=int, default=0, help="noise seed (default: %(default)s)")
    cl.add_argument("--out", type=Path, default=None, metavar="DIR",
                    help="output folder (default: results/closed-loop/SCENARIO)")

    from singletrack.analysis.compare_report import add_compare_arguments
    from singletrack.analysis.maneuver_report import add_maneuver_arguments
    from singletrack.analysis.topp_report import add_topp_arguments

    cmp = sub.add_parser("compare", help="NMPC vs EIC vs velocity field, side by side, with a robustness set",
                         description="Runs every controller on the same plant, noise, start and actuator limits; "
                                     "writes report.md, overlay figures and comparison.json.")
    add_compare_arguments(cmp)

    mn = sub.add_parser("maneuver", help="minimum-time maneuver OCP of the Ch.2 motorcycle",
                        description="Direct-collocation minimum-time maneuvers; writes solution.nc, figures and "
                                    "result.json. Exit status 0 when the OCP solved, 1 otherwise.")
    add_maneuver_arguments(mn)

    tp = sub.add_parser("topp", help="time-optimal speed profile along a path (TOPP)",
                        description="Fastest speed profile under friction-ellipse, lean, load-transfer, speed and "
                                    "power limits; writes profile.nc, speed.png, gg.png, active.png, result.json.")
    add_topp_arguments(tp)

    ct = sub.add_parser("contact", help="Ch.4 tire-road contact figures (Figs 4.13, 4.15-4.18)",
                        description="Beam-spring stick-slip contact solved as a convex program; writes the "
                                    "deformation/stick-slip maps and centre-line stresses and contact_summary.json.")
    ct.add_argument("--fx", type=_finite, nargs="+", default=[44.5, 89.0, 133.5], help="F_fx values, N")
    ct.add_argument("--fy", type=_finite, nargs="+", default=[44.5, 89.0, 133.5], help="F_fy values, N")
    ct.add_argument("--bending-sign", dest="bending_sign", choices=["printed", "restoring"], default="printed",
                    help="sign of the bending force (4.12): as printed, or restoring (docs/errata.md)")
    ct.add_argument("--out", type=Path, default=Path("results") / "contact", metavar="DIR")

    doa = sub.add_parser("doa", help="domain of attraction of a balance controller (Ch.3) or reversed Van der Pol",
                         description="Region estimates: analytic (3.11), sampling, SOS certificate, reachability; "
                                     "writes region.json and region.png.")
    doa.add_argument("--system", choices=["stationary-bicycle", "gyro-bicycle", "rider-bicycle", "van-der-pol"],
                     required=True)
    doa.add_argument("--method", choices=["analytic", "sampling", "sos", "reachability"], default="sampling")
    doa.add_argument("--K", type=_positive("--K"), default=20.0, help="SMC gain of (3.9)")
    doa.add_argument("--lam", type=_positive("--lam"), default=1.0, help="SMC surface slope of (3.9)")
    doa.add_argument("--out", type=Path, default=Path("results") / "doa", metavar="DIR")

    est = sub.add_parser("estimate", help="Ch.5 rider trunk and bicycle roll estimation (EKF) on a synthetic ride",
                         description="Simulates a 2-minute ride with known truth and its 50 Hz IMU, seat and load-cell "
                                     "measurements, runs the EKF of section 5.3 and a strapdown baseline; writes "
                                     "estimates.nc, figures and metrics.json.")
    est.add_argument("--scenario", choices=["indoor-circle", "outdoor"], default="indoor-circle")
    est.add_argument("--style", choices=["mild", "aggressive"], default="mild", help="rider trunk motion")
    est.add_argument("--bias-model", dest="bias_model", choices=["on", "off"], default="on",
                     help="random-walk gyro bias states (5.15) in the filter (default: %(default)s)")
    est.add_argument("--seed", type=int, default=0, help="ride and noise seed (default: %(default)s)")
    est.add_argument("--out", type=Path, default=Path("results") / "estimate", metavar="DIR")

    par = sub.add_parser("params", help="print a parameter set with units and sources")
    par.add_argument("name", help="motorcycle, coupled_tire, bikebot, psecr, beam_spring, rider_sensing, rider_bicycle")

    whip = sub.add_parser("whipple", help="Meijaard 2007 benchmark bicycle: eigenvalues and critical speeds")
    whip.add_argument("--v-max", type=_positive("--v-max"), default=10.0, metavar="M_PER_S",
                      help="largest speed of the eigenvalue sweep, m/s")
    whip.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder (default: results/whipple)")
    return parser


def _simulate(args) -> int:
    from singletrack.analysis.io import save_dataset, save_json
    from singletrack.analysis.plots import plot_timeseries, plot_xy
    from singletrack.models import motorcycle
    from singletrack.models.core import IntegratorOptions
    from singletrack.mpc.simulation import MeasurementNoise, roll_limit, simulate
    from singletrack.mpc.steer_step import SteerStepController, SteerStepOptions

    out = args.out or Path("results") / "simulate"
    ratio = args.control_period / args.dt
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise SingletrackError(f"--control-period {args.control_period} must be a multiple of --dt {args.dt}")
    t_start = time.perf_counter()
    plant = motorcycle(tire=args.tire)
    options = SteerStepOptions(v_rx=args.speed, sigma_step=args.steer_step, t_step=args.t_step,
                               ramp_time=args.ramp, stabilize=not args.no_stabilize)
    controller = SteerStepController(plant, options)
    x0 = controller.turns[0].state
    noise = MeasurementNoise.dissertation(plant) if args.noise else None
    ds = simulate(plant, controller, x0, args.t_final, args.dt, control_period=args.control_period, noise=noise,
                  seed=args.seed, integrator=IntegratorOptions(method="rk4", substeps=2), progress=sys.stderr.isatty(),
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


def _closed_loop(args) -> int:
    from singletrack.analysis.scenarios import run_scenario

    out = args.out or Path("results") / "closed-loop" / args.scenario
    result = run_scenario(args.scenario, args.controller, out=out, seed=args.seed, t_final=args.t_final,
                          beta_2=args.beta2, v0=args.v0, variant=args.variant, progress=sys.stderr.isatty())
    m = result.metrics
    lap = "no lap" if m["lap_time_s"] is None else f"lap {m['lap_time_s']:.1f} s"
    print(f"{args.scenario} ({result.controller}): {m['termination']} at t = {m['t_end_s']:.2f} s; "
          f"position error rms {m['rms_position_error_m']:.2f} m, max {m['max_position_error_m']:.2f} m; "
          f"max roll {m['max_roll_deg']:.1f} deg; {lap}; wall {m['wall_time_s']:.1f} s; wrote {out}/")
    return 0


def _params(args) -> int:
    from singletrack.models.params import load_params

    p = load_params(args.name)
    print(f"{p.table()}  ({type(p).__name__})")
    for key in p.keys():
        value = getattr(p, key)
        print(f"  {key:16s} {value:<14.6g} {p.unit(key):8s} {p.source(key)}")
    return 0


def _whipple(args) -> int:
    from singletrack.analysis.io import save_json
    from singletrack.models import whipple_benchmark

    out = args.out or Path("results") / "whipple"
    bike = whipple_benchmark()
    crit = bike.critical_speeds()
    speeds = np.linspace(0.0, args.v_max, 201)
    eig = bike.eigenvalues(speeds)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from singletrack.analysis.plots import save_figure

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k in range(eig.shape[1]):
        ax.plot(speeds, eig[:, k].real, "k.", ms=2)
        ax.plot(speeds, np.abs(eig[:, k].imag), ".", color="tab:blue", ms=2)
    for v, name in ((crit.weave, "weave"), (crit.capsize, "capsize")):
        ax.axvline(v, color="tab:red", lw=0.8)
        ax.text(v, ax.get_ylim()[1] * 0.9, f" {name} {v:.4f} m/s", color="tab:red", fontsize=8)
    ax.set(xlabel="speed v (m/s)", ylabel="eigenvalue (1/s)", ylim=(-10, 10),
           title="Meijaard et al. 2007 benchmark: Re (black), |Im| (blue)")
    save_figure(fig, out / "eigenvalues.png")
    summary = {"weave_speed_m_s": crit.weave, "capsize_speed_m_s": crit.capsize,
               "eigenvalues": {f"{v:g}": [[z.real, z.imag] for z in bike.eigenvalues(v)] for v in (0, 1, 5, 10)}}
    save_json(summary, out / "summary.json")
    print(f"weave speed {crit.weave:.12f} m/s, capsize speed {crit.capsize:.12f} m/s; wrote {out}/")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``singletrack`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    from singletrack.analysis.compare_report import compare_cli
    from singletrack.analysis.contact_report import contact_cli
    from singletrack.analysis.doa_report import doa_cli
    from singletrack.analysis.estimate_report import estimate_cli
    from singletrack.analysis.maneuver_report import maneuver_cli
    from singletrack.analysis.topp_report import topp_cli

    handlers = {"simulate": _simulate, "closed-loop": _closed_loop, "params": _params, "whipple": _whipple,
                "topp": topp_cli, "contact": contact_cli, "doa": doa_cli,
                "maneuver": maneuver_cli, "compare": compare_cli,
                "estimate": estimate_cli}
    try:
        return handlers[args.command](args)
    except SingletrackError as exc:
        print(f"singletrack {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
