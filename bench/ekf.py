"""Benchmark: the Ch.5 rider EKF on seeded synthetic rides (Table 5.2, Figs 5.6, 5.8, 5.10).

Run:  .venv/bin/python bench/ekf.py [--seeds-indoor 20] [--seeds-outdoor 10]  ->  bench/results/ekf.json

Sections
--------
1. Consistency: NEES of the bias-model EKF over 20 seeded indoor rides per style (120 s each),
   the 20-run average at each sample against the two-sided 95 % chi^2 band
   ``[chi2_0.025(20 n), chi2_0.975(20 n)] / 20``; the fraction of samples inside and the mean.
2. RMS table beside Table 5.2: indoor/outdoor x mild/aggressive x bias model on/off, mean +- SD
   of the per-ride RMS over the seeds (the text: 5 subjects), and the strapdown RMS.
3. Drift: RMS over the first and the last 30 s of each ride, EKF and strapdown.
4. Convergence from a 30 deg ``phi_h`` error (Fig. 5.10): time until ``|error| < 2 deg`` for good.
5. Wall time: EKF loop time per sample against the 20 ms sampling period, and against the
   strapdown loop in the same process.
6. Model mismatch (indoor, mild, bias model on, 5 seeds): an unmodelled 5 N m pedalling/arm
   torque, the Newton lateral seat force instead of the model (5.13), and both; shows how far
   the synthetic RMS moves towards Table 5.2 when the truth leaves the EKF's model.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from singletrack.analysis.estimate_report import CALIBRATION_SEED_OFFSET, convergence_time
from singletrack.analysis.io import save_json
from singletrack.analysis.rides import RideOptions, synthetic_ride
from singletrack.models import rider_ch5 as rc
from singletrack.mpc.estimation import (
    ANGLES,
    RiderFilterOptions,
    chi2_band,
    nees,
    rider_inputs,
    run_rider_filter,
    strapdown,
)

DEG = 180 / math.pi
TABLE_5_2 = {  # mean, SD (deg), printed
    ("indoor-circle", "on"): {"phi_h": (3.42, 1.34), "theta": (1.62, 1.06), "phi": (5.56, 1.45), "phi_b": (0.82, 0.31)},
    ("indoor-circle", "off"): {"phi_h": (3.73, 1.46), "theta": (1.84, 1.09), "phi": (5.81, 1.42), "phi_b": (0.84, 0.33)},
    ("outdoor", "on"): {"phi_h": (4.46, 1.62), "theta": (4.01, 1.61), "phi": (6.18, 2.43), "phi_b": (2.31, 0.89)},
    ("outdoor", "off"): {"phi_h": (4.42, 1.75), "theta": (4.18, 1.63), "phi": (6.24, 2.39), "phi_b": (2.30, 0.88)},
}


def _rms(e):
    return np.sqrt(np.mean(e**2, axis=0)) * DEG


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds-indoor", type=int, default=20)
    ap.add_argument("--seeds-outdoor", type=int, default=10)
    ap.add_argument("--seeds-convergence", type=int, default=10)
    ap.add_argument("--seeds-mismatch", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "ekf.json")
    args = ap.parse_args(argv)
    params = rc.ch5_params()
    t_start = time.perf_counter()
    results = {"table": [], "nees": {}, "drift": {}, "convergence": {}, "mismatch": {}, "wall_time": {}}
    loop_times, sd_times, n_samples = [], [], 0
    for scenario, n_seeds in (("indoor-circle", args.seeds_indoor), ("outdoor", args.seeds_outdoor)):
        if n_seeds < 2:  # mean +- SD needs two rides
            continue
        for style in ("mild", "aggressive"):
            per = {"on": {"rms": [], "sd": [], "nees_t": [], "first": [], "last": [], "sd_first": [], "sd_last": []},
                   "off": {"rms": [], "sd": [], "nees_t": [], "first": [], "last": [], "sd_first": [], "sd_last": []}}
            for seed in range(n_seeds):
                ds = synthetic_ride(scenario, style, seed, params=params)
                cal = synthetic_ride(scenario, style, seed + CALIBRATION_SEED_OFFSET, params=params)
                t = ds["time"].values
                first, last = t <= 30.0, t >= t[-1] - 30.0
                for bm in ("on", "off"):
                    ekf, res, x_sd, x_true = run_rider_filter(ds, cal, params, RiderFilterOptions(bias_model=bm == "on"))
                    e = res.x - x_true
                    esd = x_sd - x_true[:, :4]
                    d = per[bm]
                    d["rms"].append(_rms(e[:, :4]))
                    d["sd"].append(_rms(esd))
                    d["nees_t"].append(nees(e, res.P))
                    d["first"].append(_rms(e[first, :4]))
                    d["last"].append(_rms(e[last, :4]))
                    d["sd_first"].append(_rms(esd[first]))
                    d["sd_last"].append(_rms(esd[last]))
                    loop_times.append(res.wall_time_s)
                    n_samples += len(t)
                if scenario == "indoor-circle" and style == "mild" and seed == 0:
                    U = rider_inputs(ds)
                    t0 = time.perf_counter()
                    strapdown(rc.ekf_model(params, False), 0.02, U, x_true[0, :4])
                    sd_times.append(time.perf_counter() - t0)
            for bm in ("on", "off"):
                d = per[bm]
                rms, sd = np.array(d["rms"]), np.array(d["sd"])
                row = {"scenario": scenario, "style": style, "bias_model": bm, "seeds": n_seeds,
                       "rms_deg_mean": dict(zip(ANGLES, rms.mean(0))), "rms_deg_sd": dict(zip(ANGLES, rms.std(0, ddof=1))),
                       "strapdown_rms_deg_mean": dict(zip(ANGLES, sd.mean(0))),
                       "strapdown_rms_deg_sd": dict(zip(ANGLES, sd.std(0, ddof=1))),
                       "ekf_below_strapdown_all_runs": {a: bool(np.all(rms[:, i] < sd[:, i])) for i, a in enumerate(ANGLES)},
                       "table_5_2": TABLE_5_2[(scenario, bm)]}
                results["table"].append(row)
                nt = np.array(d["nees_t"])  # (runs, N)
                dof = 7 if bm == "on" else 4
                lo, hi = chi2_band(dof, nt.shape[0])
                avg = nt.mean(0)
                results["nees"][f"{scenario}/{style}/bias_{bm}"] = {
                    "runs": int(nt.shape[0]), "dof": dof, "band_95": [lo, hi], "mean": float(avg.mean()),
                    "median_over_time": float(np.median(avg)), "fraction_inside_band": float(np.mean((avg > lo) & (avg < hi))),
                    "fraction_above_band": float(np.mean(avg >= hi)), "per_run_mean": nt.mean(1).tolist()}
                results["drift"][f"{scenario}/{style}/bias_{bm}"] = {
                    "ekf_first30_rms_deg": dict(zip(ANGLES, np.mean(d["first"], 0))),
                    "ekf_last30_rms_deg": dict(zip(ANGLES, np.mean(d["last"], 0))),
                    "strapdown_first30_rms_deg": dict(zip(ANGLES, np.mean(d["sd_first"], 0))),
                    "strapdown_last30_rms_deg": dict(zip(ANGLES, np.mean(d["sd_last"], 0)))}
                print(f"{scenario:14s} {style:10s} BM {bm:3s}  EKF RMS " +
                      " ".join(f"{a} {m:.2f}+-{s:.2f}" for a, m, s in zip(ANGLES, rms.mean(0), rms.std(0, ddof=1))) +
                      "  | strapdown " + " ".join(f"{m:.2f}" for m in sd.mean(0)) +
                      f"  | NEES {avg.mean():.2f} (dof {dof}, band [{lo:.2f}, {hi:.2f}], inside "
                      f"{100 * np.mean((avg > lo) & (avg < hi)):.0f} %)", flush=True)

    # Convergence from a 30 deg phi_h error (Fig. 5.10).
    short = RideOptions(duration=30.0)
    for style in ("mild", "aggressive"):
        times = []
        for seed in range(args.seeds_convergence):
            ds = synthetic_ride("indoor-circle", style, seed, params=params, options=short)
            cal = synthetic_ride("indoor-circle", style, seed + CALIBRATION_SEED_OFFSET, params=params)
            x0 = np.r_[[ds[a].values[0] for a in ANGLES], np.zeros(3)]
            x0[0] += math.radians(30)
            opts = RiderFilterOptions()
            std = [math.radians(30)] + list(opts.P0_std[1:]) + [params.assumptions.sigma_b] * 3
            _, res, _, xt = run_rider_filter(ds, cal, params, opts, x0=x0, P0=np.diag(np.square(std)))
            times.append(convergence_time(ds["time"].values, res.x[:, 0] - xt[:, 0], math.radians(2.0)))
        ok = [x for x in times if x is not None]
        results["convergence"][f"indoor-circle/{style}"] = {
            "init_error_deg": 30.0, "threshold_deg": 2.0, "times_s": times,
            "mean_s": float(np.mean(ok)) if ok else None, "max_s": float(np.max(ok)) if ok else None,
            "text_s": 6.0}
        print(f"convergence {style}: " + ", ".join("never" if x is None else f"{x:.2f}" for x in times), flush=True)

    # Model mismatch.
    for label, ro in (("unmodeled_torque_5Nm", RideOptions(unmodeled_torque=5.0)),
                      ("seat_lateral_newton", RideOptions(seat_lateral="newton")),
                      ("both", RideOptions(unmodeled_torque=5.0, seat_lateral="newton"))):
        rms, nm = [], []
        for seed in range(args.seeds_mismatch):
            ds = synthetic_ride("indoor-circle", "mild", seed, params=params, options=ro)
            cal = synthetic_ride("indoor-circle", "mild", seed + CALIBRATION_SEED_OFFSET, params=params, options=ro)
            _, res, _, xt = run_rider_filter(ds, cal, params)
            e = res.x - xt
            rms.append(_rms(e[:, :4]))
            nm.append(float(nees(e, res.P).mean()))
        rms = np.array(rms)
        results["mismatch"][label] = {"scenario": "indoor-circle", "style": "mild", "bias_model": "on",
                                      "seeds": args.seeds_mismatch, "rms_deg_mean": dict(zip(ANGLES, rms.mean(0))),
                                      "rms_deg_sd": dict(zip(ANGLES, rms.std(0, ddof=1))), "nees_mean": float(np.mean(nm))}
        print(f"mismatch {label:22s} EKF RMS " + " ".join(f"{a} {m:.2f}+-{s:.2f}" for a, m, s in
                                                       zip(ANGLES, rms.mean(0), rms.std(0, ddof=1)))
              + f"  NEES {np.mean(nm):.2f}", flush=True)

    per_sample = float(np.sum(loop_times) / n_samples)
    results["wall_time"] = {
        "ekf_loop_per_sample_s": per_sample, "sampling_period_s": 0.02, "realtime_ratio": per_sample / 0.02,
        "strapdown_per_sample_s": float(np.mean(sd_times) / 6001) if sd_times else None,
        "ekf_over_strapdown": float(per_sample / (np.mean(sd_times) / 6001)) if sd_times else None,
        "bench_total_s": time.perf_counter() - t_start}
    print(f"EKF {1e6 * per_sample:.0f} us/sample = {100 * per_sample / 0.02:.2f} % of the 20 ms period; "
          f"total {results['wall_time']['bench_total_s']:.0f} s", flush=True)
    save_json(results, args.out)
    return results


if __name__ == "__main__":
    main()
