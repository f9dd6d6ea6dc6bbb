"""NMPC path following beside the velocity field (and NMPC tracking in time) on agile-eight and eight-path.

    .venv/bin/python bench/nmpc_path.py [--laps-agile 2] [--laps-eight 1] [--quick]

Set-up (as `singletrack.analysis.compare`): plant `motorcycle(tire="coupled")` (the scenarios' exact
coupled tires (2.61)-(2.62)), start on the path at its speed on its steady turn
(`scenario_initial_state` with ``v0 = None``), the §2.6.3 noise (seed 0), 50 Hz sample-and-hold,
plant step 5 ms (RK4, 2 substeps), a fall at |phi_b| > 60 deg.  Controllers, all in this process:

* ``nmpc-path``: `NMPCPathFollowing` (prediction model ``coupled_smooth``, N = 40, dt = 0.05 s,
  4 RK4 substeps, OSQP with proxqp as second try, soft roll/slip bounds), the run stops once
  its path parameter has done the requested laps;
* ``velocity-field``: `VelocityFieldPathFollowing` (§2.6.2), ``"augmented"`` variant (as compare),
  the scenario's beta_1, beta_2, run for the same time as ``nmpc-path`` took;
* ``nmpc-tracking`` (agile-eight only): `NMPCTracking` with tau as time, until it falls or 5 s.

Scores: lap time (from ``info_tau``, `singletrack.analysis.metrics`), the distance of the rear contact
to the path by an independent Newton projection (RMS, max; the contouring error of a path follower),
the distance to the controller's own reference point, max roll, step times against the 20 ms period.

Writes bench/results/nmpc_path.json.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from singletrack.analysis.metrics import scenario_metrics
from singletrack.analysis.scenarios import SCENARIOS, scenario_initial_state, scenario_reference
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.mpc.nmpc import NMPCOptions, NMPCPathFollowing, NMPCTracking, PathFollowingOptions, project_on_path
from singletrack.mpc.simulation import MeasurementNoise, roll_limit, simulate
from singletrack.mpc.velocity_field import VelocityFieldOptions, VelocityFieldPathFollowing

PERIOD = 0.02  # control period, s
PRED = motorcycle(tire="coupled_smooth")
PLANT = motorcycle(tire="coupled")


def distance_to_path(ds, path) -> np.ndarray:
    """Distance (m) of the plant's rear contact to the path at each control instant (sequential projection)."""
    tc = ds["control_time"].values
    X, Y = ds["X"].sel(time=tc).values, ds["Y"].sel(time=tc).values
    s, out = 0.0, []
    for x, y in zip(X, Y):
        s = project_on_path(path, x, y, max(s - 0.5, 0.0), s + 0.5, samples=60)
        p = np.asarray(path.evaluate(s, 0))[0]
        out.append(float(np.hypot(x - p[0], y - p[1])))
    return np.array(out)


def run(name: str, kind: str, t_final: float, laps: float | None = None) -> dict:
    spec = replace(SCENARIOS[name], v0=None)
    ref = scenario_reference(name)
    x0 = scenario_initial_state(PLANT, ref, spec)
    t_build = time.perf_counter()
    if kind == "nmpc-path":
        ctrl = NMPCPathFollowing(PRED, ref)
    elif kind == "nmpc-tracking":
        ctrl = NMPCTracking(PRED, ref, NMPCOptions())
    else:
        ctrl = VelocityFieldPathFollowing(PLANT, ref, VelocityFieldOptions(
            beta_1=spec.beta_1, beta_2=spec.beta_2, feedforward_acceleration=True, error_length=10.0, h=3.0))
    build = time.perf_counter() - t_build
    fall = roll_limit(PLANT, 60.0)
    target = None if laps is None else laps * ref.period

    def stop(t, x):
        r = fall(t, x)
        if r is None and target is not None and getattr(ctrl, "s", -np.inf) >= target:
            return f"done: {laps:g} laps"
        return r

    t0 = time.perf_counter()
    ds = simulate(PLANT, ctrl, x0, t_final, 0.005, control_period=PERIOD, noise=MeasurementNoise.dissertation(PLANT),
                  seed=0, integrator=IntegratorOptions("rk4", substeps=2), stop_when=stop)
    wall = time.perf_counter() - t0
    m = scenario_metrics(ds, ref.period)
    dist = distance_to_path(ds, ref)
    detail = str(ds.attrs.get("termination_detail", ""))
    fell = detail.startswith("fall")
    row = {"scenario": name, "controller": kind, "termination": "fall" if fell else
           ("laps done" if detail.startswith("done") else str(ds.attrs["termination"])),
           "t_end_s": float(ds["time"].values[-1]), "build_s": build, "wall_s": wall,
           "tau_end": float(ds["info_tau"].values[-1]) if "info_tau" in ds else None,
           "lap_time_s": m["lap_time_s"], "rms_distance_to_path_m": float(np.sqrt(np.mean(dist**2))),
           "max_distance_to_path_m": float(dist.max()), "rms_position_error_m": m["rms_position_error_m"],
           "max_roll_deg": m["max_roll_deg"]}
    if "info_tau" in ds:
        tau = ds["info_tau"].values
        laps_done = np.floor((tau - tau[0]) / ref.period + 1e-12)
        done = np.flatnonzero(np.diff(laps_done) > 0)
        row["lap_end_times_s"] = [float(ds["control_time"].values[i + 1]) for i in done]
    if kind.startswith("nmpc"):
        st = ds["info_solve_time"].values
        row.update({"fallbacks": int(ds["info_failures"].values[-1]), "median_step_s": float(np.median(st)),
                    "p95_step_s": float(np.percentile(st, 95)), "max_step_s": float(st.max()),
                    "median_step_fraction_of_period": float(np.median(st)) / PERIOD})
    if kind == "nmpc-path":
        ec = ds["info_contouring_error"].values
        el = ds["info_lag_error"].values
        row.update({"rms_contouring_error_m": float(np.sqrt(np.mean(ec**2))), "max_contouring_error_m":
                    float(np.abs(ec).max()), "rms_lag_error_m": float(np.sqrt(np.mean(el**2))),
                    "min_tau_dot": float(ds["info_tau_dot"].values.min()),
                    "backup_qp_steps": int(ds["info_backup_qp"].values.astype(bool).sum())})
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laps-agile", type=float, default=2.0)
    ap.add_argument("--laps-eight", type=float, default=1.0)
    ap.add_argument("--quick", action="store_true", help="0.5 lap of agile-eight, 0.1 lap of eight-path")
    a = ap.parse_args()
    if a.quick:
        a.laps_agile, a.laps_eight = 0.5, 0.1
    rows = []
    for name, laps in (("agile-eight", a.laps_agile), ("eight-path", a.laps_eight)):
        period = scenario_reference(name).period
        r = run(name, "nmpc-path", laps * period * 1.6 + 1.0, laps)  # time cap: v_s down to ~0.6 on average
        rows.append(r)
        print(json.dumps(r), flush=True)
        rows.append(run(name, "velocity-field", r["t_end_s"]))
        print(json.dumps(rows[-1]), flush=True)
        if name == "agile-eight":
            rows.append(run(name, "nmpc-tracking", min(5.0, r["t_end_s"])))
            print(json.dumps(rows[-1]), flush=True)
    out = {"control_period_s": PERIOD, "path_options": repr(PathFollowingOptions()),
           "nmpc_options": repr(NMPCOptions()), "rows": rows}
    path = Path(__file__).parent / "results" / "nmpc_path.json"
    path.parent.mkdir(exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2))
    tmp.replace(path)
    for r in rows:
        print(f"{r['scenario']:12s} {r['controller']:15s} {r['termination']:10s} t={r['t_end_s']:6.2f}s "
              f"lap={r['lap_time_s']} rms_dist={r['rms_distance_to_path_m']:.3f} "
              f"max_dist={r['max_distance_to_path_m']:.3f} roll={r['max_roll_deg']:.1f} "
              f"step_med={r.get('median_step_s')} fallbacks={r.get('fallbacks')}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
