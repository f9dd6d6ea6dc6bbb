"""Fig. 3.4: SMC steering-balance DOA for K in {10, 20, 40} (lam = 1): analytic strip (3.11), sampled DOA
(closed loop on (3.8) with |phi_g| <= pi/3), the SOS-certified invariant part of the strip (polytopic Taylor
model, degree 2) and the maximal region (reachability: one max-radius OCP per ray on singletrack.ocp.OCP).
Writes results/figures/fig_3_4.png and bench/results/fig_3_4.json."""

import json
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from singletrack.analysis.doa import estimate_region, smc_closed_loop
from singletrack.analysis.plots import save_figure

ROOT = Path(__file__).resolve().parents[1]


def main() -> dict:
    out = {}
    fig = Figure(figsize=(12, 4))
    box = (math.radians(3.0), 0.1)
    reach = None
    for i, K in enumerate((10, 20, 40)):
        cl = smc_closed_loop(K=K, lam=1.0, box=box, polynomialize=True)
        a = estimate_region(cl, "analytic", n_grid=201)
        s = estimate_region(cl, "sampling", n=100 * 100, t_final=8.0, dt=2e-3, tol=1e-4)
        c = estimate_region(cl, "sos", degree=2, iterations=6)
        if reach is None:  # the maximal region does not depend on the controller
            reach = estimate_region(cl, "reachability", n_rays=48)
        g = np.linspace(-box[0], box[0], 201)
        h = np.linspace(-box[1], box[1], 201)
        P = np.array([(x, y) for x in g for y in h])
        ins, ina, inr, inc = s.contains(P), a.contains(P), reach.contains(P), c.contains(P)
        out[f"K{K}"] = {"analytic_area": a.area, "sampled_area": s.area, "maximal_area": reach.area,
                        "sos_certified_area": c.area, "sos_certified": c.certified,
                        "ratio_doa_maximal": s.area / reach.area, "ratio_certified_sampled": c.area / s.area,
                        "strip_fraction_in_sampled": float((ina & ins).sum() / max(ina.sum(), 1)),
                        "sampled_fraction_in_maximal": float((ins & inr).sum() / max(ins.sum(), 1)),
                        "certified_points_outside_sampled": int((inc & ~ins).sum()),
                        "certified_points": int(inc.sum()),
                        "sampling_wall_time_s": s.solve_time_s, "sos_wall_time_s": c.solve_time_s,
                        "samples_per_second": s.statistics["samples_per_second"]}
        ax = fig.add_subplot(1, 3, i + 1)
        d = np.degrees(P)
        ax.plot(d[ins, 0], d[ins, 1], ".", ms=1, color="tab:blue", label="sampled DOA")
        ax.plot(d[ina, 0], d[ina, 1], ".", ms=1, color="tab:orange", alpha=0.5, label="strip (3.11)")
        ax.plot(d[inc, 0], d[inc, 1], ".", ms=1, color="tab:green", label="SOS certified")
        rb = np.degrees(np.vstack([reach.boundary, reach.boundary[:1]]))
        ax.plot(rb[:, 0], rb[:, 1], "k-", lw=1, label="maximal (reachability)")
        ax.set_title(f"K = {K}, lambda = 1")
        ax.set_xlabel("phi_b (deg)")
        ax.set_ylabel("dphi_b (deg/s)")
        if i == 0:
            ax.legend(loc="upper right", fontsize=7, markerscale=8)
    out["reachability_wall_time_s"] = reach.solve_time_s
    out["reachability_statuses"] = reach.statistics.get("statuses")
    save_figure(fig, ROOT / "results" / "figures" / "fig_3_4.png")
    (ROOT / "bench" / "results").mkdir(exist_ok=True)
    (ROOT / "bench" / "results" / "fig_3_4.json").write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
