"""The OCP-reference scenarios of `singletrack compare` (issue 19): tracking the minimum-time laps, and the launch.

=======================  =====================================================================
``agile-eight-optimal``  `LapTrackingNMPC` on the lap OCP of (2.67), tightened (corridor 1.4 m,
                         roll 52 deg, slips 0.85 of peak) with soft loads >= 250 N
``eight-optimal``        `LapTrackingNMPC` on the lap OCP of (2.66) with loads >= 250 N and the
                         corridor 1.4 m (`EIGHT_LAP`), soft loads >= 250 N in the NMPC
``eight-path-launch``    the printed start of eight-path, (0, 40) at 0.1 m/s: the launch OCP onto
                         the ``eight-optimal`` lap (`singletrack.analysis.launch`), the comparison's
                         actuator limits, loads >= 250 N, corridor 1.4 m; the NMPC with the RK4
                         substeps of a stable prediction at 0.1 m/s (`launch_nmpc_options`)
=======================  =====================================================================

Each runs the one controller that has an OCP reference, ``nmpc-lap-tracking``, on the exact-tire
plant with the Sec. 2.6.3 noise (docs/reproduction.md, "tracking the minimum-time lap", for why
these settings).  ``comparison.json`` maps the controller to its metrics, with ``lap_time_s``
(None: no lap), ``wheel_lift`` (bool) and ``ocp_lap_time_s`` (the reference's lap; for the
launch the standing lap: launch + the lap from the join).

Why the eight's lap has a load margin (measured, `bench/lap_tracking.py --lap eight-laptime`)
-------------------------------------------------------------------------------------------
The minimum-time lap of (2.66) accelerates out of its curves at the wheelie limit: its front load
is 2-35 N over long arcs (1.6 N at 3.48 s of the N = 40 lap).  A closed loop on the noisy plant
loses up to ~200 N against its reference there (the 250 N of `LOAD_MARGIN`: agile-eight's measured
197 N deficit rounded up), so tracking that lap lifts the front wheel (11.06 s, -113 N on the lap
tightened in corridor, roll and slips; 3.30 s on the optimum itself), and the NMPC's own soft bound
``F_z >= 250 N`` fights a reference that violates it.  The lap re-solved with the same 250 N as a
hard bound gives the closed loop that headroom (no lift); the corridor 1.4 m leaves 0.1 m for the
closed loop's lateral error (measured 0.034 m beyond a 1.5 m lap's edge with the margin alone).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["OPTIMAL_SCENARIOS", "LAP_TRACKING_CONTROLLER", "run_optimal_scenario", "optimal_entry", "EIGHT_LAP"]

OPTIMAL_SCENARIOS = ("agile-eight-optimal", "eight-optimal", "eight-path-launch")
LAP_TRACKING_CONTROLLER = "nmpc-lap-tracking"
#: The tightened agile-eight lap OCP (corridor m, roll deg, slip margin).
TIGHTENED = dict(corridor=1.4, phi_max_deg=52.0, slip_margin=0.85)
#: The NMPC's soft load bound, N (and the OCP's load bound of the eight and the launch).
LOAD_MARGIN = 250.0
#: The eight's lap OCP (module docstring): loads >= LOAD_MARGIN, corridor 1.4 m, else the optimum's bounds.
EIGHT_LAP = dict(corridor=1.4, load_margin=LOAD_MARGIN)


def optimal_entry(metrics: dict) -> dict:
    """The JSON entry of one run: every metric but the arrays, with the three keys of the issue."""
    m = {k: v for k, v in metrics.items() if not k.startswith("_")}
    m["lap_time_s"] = metrics.get("lap_time_s")
    m["wheel_lift"] = bool(metrics.get("wheel_lift"))
    m["ocp_lap_time_s"] = metrics.get("ocp_lap_time_s")
    return m


def _eight_lap(cache: Path):
    from singletrack.analysis.lap_tracking import optimal_lap

    e = EIGHT_LAP
    return optimal_lap("eight-laptime", **e,
                       cache=cache / f"eight-laptime_N40_w{e['corridor']:g}_lm{e['load_margin']:g}.npz")


def run_optimal_scenario(scenario: str, out, seed: int = 0, cache: Path | None = None, progress=None) -> dict:
    """Run ``scenario`` (one of `OPTIMAL_SCENARIOS`); write ``comparison.json`` and ``report.md`` into ``out``.

    ``progress`` (callable(str), e.g. `singletrack.analysis.compare.study`'s stderr printer) receives a
    line per reference and a tenth of the closed loop (`closed_loop_progress`).
    """
    import time

    from singletrack._validate import one_of
    from singletrack.analysis.io import atomic_path, save_json
    from singletrack.analysis.lap_tracking import optimal_lap, plot_lap_tracking, run_lap_tracking

    one_of("scenario", scenario, OPTIMAL_SCENARIOS)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache) if cache is not None else out
    say = progress or (lambda line: None)
    t0 = time.perf_counter()
    say(f"{scenario}: OCP reference (cached under {cache})")
    if scenario == "eight-path-launch":
        from singletrack.analysis.compare.cases import ACTUATOR_LIMITS
        from singletrack.analysis.launch import launch_reference, plot_launch, run_launch
        from singletrack.ocp.maneuvers.launch import LaunchOptions
        from singletrack.ocp.maneuvers.options import ManeuverOptions

        lap = _eight_lap(cache)
        say(f"{scenario}: lap OCP {lap.period:.3f} s ({time.perf_counter() - t0:.0f} s wall); the launch OCP")
        w = EIGHT_LAP["corridor"]
        ref = launch_reference(lap, options=LaunchOptions(actuator_limits=ACTUATOR_LIMITS, load_margin=LOAD_MARGIN,
                                                          maneuver=ManeuverOptions(corridor=w)),
                               cache=cache / f"eight_launch_tau10_limits_m{LOAD_MARGIN:g}_w{w:g}.npz")
        say(f"{scenario}: launch OCP {ref.launch_time:.3f} s, standing lap {ref.period:.3f} s "
            f"({time.perf_counter() - t0:.0f} s wall); closed loop")
        run = run_launch(ref, seed=seed, actuator_limits=ACTUATOR_LIMITS, load_margin=LOAD_MARGIN, progress=say)
        fig = plot_launch(run, out / "launch.png", t_max=8.0)
    else:
        if scenario == "agile-eight-optimal":
            name, t = "agile-eight-laptime", TIGHTENED
            ref = optimal_lap(name, cache=cache / f"{name}_N40_w{t['corridor']:g}_phi{t['phi_max_deg']:g}"
                                                  f"_sm{t['slip_margin']:g}.npz", **t)
        else:
            name, ref = "eight-laptime", _eight_lap(cache)
        say(f"{scenario}: lap OCP {ref.period:.3f} s ({time.perf_counter() - t0:.0f} s wall); closed loop")
        run = run_lap_tracking(ref, seed=seed, curve=name, load_margin=LOAD_MARGIN, progress=say)
        fig = plot_lap_tracking(run, out / "lap_tracking.png", curve=name)
    entry = optimal_entry(run.metrics)
    data = {"scenario": scenario, "seed": seed, "controllers": {LAP_TRACKING_CONTROLLER: entry},
            "figure": fig.name}
    save_json(data, out / "comparison.json")
    lap = entry["lap_time_s"]
    lines = [f"# {scenario}", "",
             f"`{LAP_TRACKING_CONTROLLER}` (exact tyre, Sec. 2.6.3 noise, seed {seed}): "
             f"lap {'none' if lap is None else f'{lap:.3f} s'} against the OCP's {entry['ocp_lap_time_s']:.3f} s, "
             f"wheel lift {'yes' if entry['wheel_lift'] else 'no'}, max distance to the curve "
             f"{entry['max_path_distance_m']:.3f} m (corridor {entry['corridor_m']:.1f} m), "
             f"run to {entry['t_end_s']:.2f} s.",
             "", f"![]({fig.name})", ""]
    with atomic_path(out / "report.md") as tmp:  # issue 18: no partial file after a kill
        tmp.write_text("\n".join(lines), encoding="utf-8")
    return data
