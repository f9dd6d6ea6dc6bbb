"""The OCP-reference scenarios of `singletrack compare` (issue 19): tracking the minimum-time laps, and the launch.

=======================  =====================================================================
``agile-eight-optimal``  `LapTrackingNMPC` on the lap OCP of (2.67), tightened (corridor 1.4 m,
                         roll 52 deg, slips 0.85 of peak) with soft loads >= 250 N
``eight-optimal``        the same on (2.66)
``eight-path-launch``    the printed start of eight-path, (0, 40) at 0.1 m/s: the launch OCP onto
                         the (2.66) lap (`singletrack.analysis.launch`), the comparison's actuator
                         limits, loads >= 250 N
=======================  =====================================================================

Each runs the one controller that has an OCP reference, ``nmpc-lap-tracking``, on the exact-tire
plant with the Sec. 2.6.3 noise (docs/reproduction.md, "tracking the minimum-time lap", for why
these settings).  ``comparison.json`` maps the controller to its metrics, with ``lap_time_s``
(None: no lap), ``wheel_lift`` (bool) and ``ocp_lap_time_s`` (the reference's lap; for the
launch the standing lap: launch + the lap from the join).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["OPTIMAL_SCENARIOS", "LAP_TRACKING_CONTROLLER", "run_optimal_scenario", "optimal_entry"]

OPTIMAL_SCENARIOS = ("agile-eight-optimal", "eight-optimal", "eight-path-launch")
LAP_TRACKING_CONTROLLER = "nmpc-lap-tracking"
#: The tightened lap OCP of every lap scenario (corridor m, roll deg, slip margin) and the load margin, N.
TIGHTENED = dict(corridor=1.4, phi_max_deg=52.0, slip_margin=0.85)
LOAD_MARGIN = 250.0


def optimal_entry(metrics: dict) -> dict:
    """The JSON entry of one run: every metric but the arrays, with the three keys of the issue."""
    m = {k: v for k, v in metrics.items() if not k.startswith("_")}
    m["lap_time_s"] = metrics.get("lap_time_s")
    m["wheel_lift"] = bool(metrics.get("wheel_lift"))
    m["ocp_lap_time_s"] = metrics.get("ocp_lap_time_s")
    return m


def run_optimal_scenario(scenario: str, out, seed: int = 0, cache: Path | None = None) -> dict:
    """Run ``scenario`` (one of `OPTIMAL_SCENARIOS`); write ``comparison.json`` and ``report.md`` into ``out``."""
    from singletrack._validate import one_of
    from singletrack.analysis.io import atomic_path, save_json
    from singletrack.analysis.lap_tracking import optimal_lap, plot_lap_tracking, run_lap_tracking

    one_of("scenario", scenario, OPTIMAL_SCENARIOS)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache) if cache is not None else out
    if scenario == "eight-path-launch":
        from singletrack.analysis.compare.cases import ACTUATOR_LIMITS
        from singletrack.analysis.launch import launch_reference, plot_launch, run_launch
        from singletrack.ocp.maneuvers.launch import LaunchOptions

        lap = optimal_lap("eight-laptime", cache=cache / "eight_ocp_N40.npz")
        ref = launch_reference(lap, options=LaunchOptions(actuator_limits=ACTUATOR_LIMITS.as_dict(),
                                                          load_margin=LOAD_MARGIN),
                               cache=cache / f"eight_launch_tau10_limits_m{LOAD_MARGIN:g}.npz")
        run = run_launch(ref, seed=seed, actuator_limits=ACTUATOR_LIMITS, load_margin=LOAD_MARGIN)
        fig = plot_launch(run, out / "launch.png", t_max=8.0)
    else:
        name = "agile-eight-laptime" if scenario == "agile-eight-optimal" else "eight-laptime"
        t = TIGHTENED
        ref = optimal_lap(name, cache=cache / f"{name}_N40_w{t['corridor']:g}_phi{t['phi_max_deg']:g}"
                                              f"_sm{t['slip_margin']:g}.npz", **t)
        run = run_lap_tracking(ref, seed=seed, curve=name, load_margin=LOAD_MARGIN)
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
