"""DOA benchmark (issue 6): sampling throughput and SOS cost as ratios against baselines run in the same
process, the Van der Pol acceptance numbers, the bicycle SOS certificates against the sampled DOA, the
maximal region by the OCP layer against ray bisection, and the gyro / rider-bicycle sampled DOAs.
Fig. 3.4 areas are in bench/fig_3_4.py. Writes bench/results/doa.json.

Run: ``.venv/bin/python bench/doa.py`` (about 6 min on 2 cores).
"""

import json
import math
import time
from pathlib import Path

import numpy as np

from singletrack.analysis.doa import (
    estimate_region,
    gyro_closed_loop,
    rider_closed_loop,
    simulate_batch,
    smc_closed_loop,
    van_der_pol,
    van_der_pol_true_area,
)
from singletrack.models.stationary_bicycle import phi_b_max_static, stationary_bicycle
from singletrack.mpc.balance import HSMCOptions


def _grid(box, n=81):
    g = [np.linspace(-b, b, n) for b in box]
    return np.array([(a, b) for a in g[0] for b in g[1]])


def sampling_baselines(out: dict) -> None:
    """Initial states per second: mapped RK4 (ours) vs the same RK4 one sample at a time vs scipy RK45."""
    from scipy.integrate import solve_ivp

    vdp = van_der_pol()
    rng = np.random.default_rng(0)
    X0 = -3 + 6 * rng.random((4000, 2))
    t = time.perf_counter()
    simulate_batch(vdp, X0, 12.0, 0.02)
    mapped = X0.shape[0] / (time.perf_counter() - t)
    few = X0[:200]
    t = time.perf_counter()
    for x in few:
        simulate_batch(vdp, x[None, :], 12.0, 0.02)
    one = few.shape[0] / (time.perf_counter() - t)

    def rhs(_t, x):
        return np.array(vdp.f(x)).ravel()

    t = time.perf_counter()
    for x in few:
        solve_ivp(rhs, (0, 12.0), x, rtol=1e-6, atol=1e-9)
    scipy_rate = few.shape[0] / (time.perf_counter() - t)
    out["sampling_throughput"] = {
        "mapped_rk4_states_per_s": mapped, "one_at_a_time_rk4_states_per_s": one,
        "scipy_rk45_states_per_s": scipy_rate, "ratio_mapped_over_one_at_a_time": mapped / one,
        "ratio_mapped_over_scipy": mapped / scipy_rate,
        "note": "reversed Van der Pol, 12 s horizon, dt 0.02 (600 RK4 steps); one-at-a-time calls "
                "simulate_batch per state, so it includes building the folded CasADi function each time; "
                "scipy RK45 at rtol 1e-6 on the same CasADi right-hand side"}


def main() -> dict:
    out: dict = {}
    A = van_der_pol_true_area()
    out["vdp_true_area"] = A
    sampling_baselines(out)
    for n in (10000, 40000):
        r = estimate_region(van_der_pol(), "sampling", n=n, t_final=12.0, dt=0.02, tol=0.05)
        out[f"vdp_sampling_{n}"] = {"area": r.area, "ratio": r.area / A, "wall_time_s": r.solve_time_s,
                                    "samples_per_second": r.statistics["samples_per_second"],
                                    "area_ci95": r.statistics["area_ci95"]}
    ref = estimate_region(van_der_pol(), "sampling", n=200 * 200, t_final=12.0, dt=0.02, tol=0.05)
    g = np.linspace(-3, 3, 201)
    P = np.array([(a, b) for a in g for b in g])
    for d in (2, 4):
        t = time.perf_counter()
        r = estimate_region(van_der_pol(), "sos", degree=d)
        wall = time.perf_counter() - t
        ins = r.contains(P)
        XT = simulate_batch(van_der_pol(), P[ins], 12.0, 0.02)
        out[f"vdp_sos_deg{d}"] = {"area": r.area, "ratio": r.area / A, "certified": r.certified,
                                  "wall_time_s": wall, "wall_time_over_sampling_40000": wall / ref.solve_time_s,
                                  "rho_history": r.statistics["rho_history"],
                                  "checks": r.statistics["checks"],
                                  "certified_points_not_converging": int((np.max(np.abs(XT), axis=1) >= 0.05).sum()),
                                  "certified_points_outside_sampled": int((ins & ~ref.contains(P)).sum()),
                                  "certified_points": int(ins.sum())}
    # ---- stationary bicycle: SOS on the polytopic Taylor model vs the sampled DOA and the strip
    box = (math.radians(3.0), 0.1)
    P = _grid(box, 101)
    for form in ("simplified", "exact"):
        cl = smc_closed_loop(K=20, lam=1.0, form=form, box=box, polynomialize=True)
        s = estimate_region(cl, "sampling", n=100 * 100, t_final=8.0, dt=2e-3, tol=1e-4)
        a = estimate_region(cl, "analytic", n_grid=201)
        for d in (2, 4):
            r = estimate_region(cl, "sos", degree=d, iterations=6)
            ins = r.contains(P)
            XT = simulate_batch(cl, P[ins], 8.0, 2e-3)
            out[f"bicycle_{form}_sos_deg{d}"] = {
                "area": r.area, "certified": r.certified, "wall_time_s": r.solve_time_s,
                "ratio_to_sampled": r.area / s.area, "ratio_to_strip": r.area / a.area,
                "sampled_area": s.area, "strip_area": a.area,
                "certified_points": int(ins.sum()),
                "certified_points_outside_sampled": int((ins & ~s.contains(P)).sum()),
                "certified_points_outside_strip": int((ins & ~a.contains(P)).sum()),
                "certified_points_not_converging": int((np.max(np.abs(XT), axis=1) >= 1e-4).sum()),
                "remainder": r.statistics["remainder"],
                "checks_passed": {k: bool(v.get("passed")) for k, v in r.statistics["checks"].items()},
                "min_gram_eigenvalue": min(v["lambda_min"] for v in r.statistics["checks"].values()
                                           if "lambda_min" in v)}
    # ---- maximal region: OCP layer (one max-radius OCP per ray) vs bisection with an Opti feasibility OCP
    cl = smc_closed_loop(K=20, lam=1.0, box=box)
    ro = estimate_region(cl, "reachability", n_rays=16, approach="ocp")
    rb = estimate_region(cl, "reachability", n_rays=16, approach="bisection")
    out["reachability_16_rays"] = {"ocp_area": ro.area, "bisection_area": rb.area,
                                   "relative_difference": abs(ro.area - rb.area) / rb.area,
                                   "max_radius_difference_deg":
                                       float(np.degrees(np.max(np.abs(ro.boundary - rb.boundary)[:, 0]))),
                                   "ocp_wall_time_s": ro.solve_time_s, "bisection_wall_time_s": rb.solve_time_s,
                                   "speedup_ocp_over_bisection": rb.solve_time_s / ro.solve_time_s,
                                   "ocp_statuses": ro.statistics["statuses"]}
    # ---- gyro bicycle (orbit) and rider bicycle sampled DOAs
    for form in ("simplified", "velocity"):
        r = estimate_region(gyro_closed_loop(form), "sampling", n=12**3, t_final=60.0, dt=5e-3, tol=math.radians(0.5))
        out[f"gyro_{form}_sampling"] = {"fraction_of_box": r.statistics["fraction"],
                                        "fraction_ci95": r.statistics["fraction_ci95"], "volume": r.area,
                                        "box": [6.0, 0.2, 0.8], "box_units": ["deg", "rad/s", "1"],
                                        "wall_time_s": r.solve_time_s,
                                        "samples_per_second": r.statistics["samples_per_second"]}
    for label, o in (("ndob_fixed_lambda", HSMCOptions(gamma=3.0, switching=False)),
                     ("no_ndob_fixed_lambda", HSMCOptions(gamma=None, switching=False)),
                     ("ndob_switching_6_13", HSMCOptions(gamma=3.0, switching=True))):
        r = estimate_region(rider_closed_loop(o), "sampling", n=6**4, t_final=15.0, dt=5e-3, tol=1e-3)
        out[f"rider_{label}_sampling"] = {"fraction_of_box": r.statistics["fraction"],
                                          "fraction_ci95": r.statistics["fraction_ci95"], "volume": r.area,
                                          "box": [0.4, 1.0, 0.2, 1.0], "wall_time_s": r.solve_time_s,
                                          "samples_per_second": r.statistics["samples_per_second"]}
    # ---- the text's numbers
    m = stationary_bicycle(form="simplified")
    o = m.outputs([0.0, 0.0], [0.0])
    f1p = float(m.outputs([1e-6, 0.0], [0.0])["f1"]) / 1e-6
    for K in (10, 20, 40):
        # (3.11) at dphi = 0, small angle: |(K/lam + f1')phi / f2| <= pi/3
        out[f"strip_3_11_K{K}_zero_rate_deg"] = math.degrees(math.pi / 3 * float(o["f2"]) / (K + f1p))
    out["phi_b_max_3_7_deg"] = math.degrees(phi_b_max_static())
    print(json.dumps(out, indent=1, default=float))
    Path(__file__).parent.joinpath("results").mkdir(exist_ok=True)
    Path(__file__).parent.joinpath("results", "doa.json").write_text(json.dumps(out, indent=1, default=float))
    return out


if __name__ == "__main__":
    main()
