"""DOA benchmark: sampling throughput (initial states/s) and SOS wall time on the reversed Van der Pol,
plus the SMC strip (3.11) numbers; Fig. 3.4 areas are in bench/fig_3_4.py. Writes bench/results/doa.json."""

import json
import math
import time
from pathlib import Path

import numpy as np

from singletrack.analysis.doa import (estimate_region, simulate_batch, smc_closed_loop, van_der_pol,
                                      van_der_pol_true_area)
from singletrack.models.stationary_bicycle import phi_b_max_static, stationary_bicycle


def main() -> dict:
    out: dict = {}
    A = van_der_pol_true_area()
    out["vdp_true_area"] = A
    for n in (10000, 40000):
        r = estimate_region(van_der_pol(), "sampling", n=n, t_final=12.0, dt=0.02, tol=0.05)
        out[f"vdp_sampling_{n}"] = {"area": r.area, "ratio": r.area / A, "wall_time_s": r.wall_time_s,
                                    "samples_per_second": r.statistics["samples_per_second"]}
    ref = estimate_region(van_der_pol(), "sampling", n=200 * 200, t_final=12.0, dt=0.02, tol=0.05)
    g = np.linspace(-3, 3, 201)
    P = np.array([(a, b) for a in g for b in g])
    for d in (2, 4):
        t = time.perf_counter()
        r = estimate_region(van_der_pol(), "sos", degree=d)
        ins = r.contains(P)
        XT = simulate_batch(van_der_pol(), P[ins], 12.0, 0.02)
        out[f"vdp_sos_deg{d}"] = {"area": r.area, "ratio": r.area / A, "certified": r.certified,
                                  "wall_time_s": time.perf_counter() - t, "rho_history": r.statistics["rho_history"],
                                  "checks": r.statistics["checks"],
                                  "certified_points_not_converging": int((np.max(np.abs(XT), axis=1) >= 0.05).sum()),
                                  "certified_points_outside_sampled": int((ins & ~ref.contains(P)).sum()),
                                  "certified_points": int(ins.sum())}
    m = stationary_bicycle(form="simplified")
    o = m.outputs([0.0, 0.0], [0.0])
    for K in (10, 20, 40):
        f1p = float(m.outputs([1e-6, 0.0], [0.0])["f1"]) / 1e-6
        # (3.11) at dphi = 0, small angle: |(K/lam + f1')phi / f2| <= pi/3
        phi = math.pi / 3 * float(o["f2"]) / (K + f1p)
        out[f"strip_3_11_K{K}_zero_rate_deg"] = math.degrees(phi)
    out["phi_b_max_3_7_deg"] = math.degrees(phi_b_max_static())
    print(json.dumps(out, indent=1, default=float))
    Path(__file__).parent.joinpath("results").mkdir(exist_ok=True)
    Path(__file__).parent.joinpath("results", "doa.json").write_text(json.dumps(out, indent=1, default=float))
    return out


if __name__ == "__main__":
    main()
