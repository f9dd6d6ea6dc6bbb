"""Figs 6.2 and 6.3: hierarchical SMC (6.9)-(6.10) with and without the NDOB (6.6) on the rider-bicycle (6.4).

6.2: tau_h = 3 N m constant, gamma = +3; 6.3: tau_h piecewise constant, a new value uniform in [-5, 5] N m
every 5 s (seed 0), gamma = +10. gamma is positive because b_1w < 0 (errata: the text's -3, -10 diverge).
lambda fixed at +lambda_0 (switching=False): the switching law (6.13) diverges; that run is recorded with
its diagnosis (switch rate, s1/s2 on the way down, the sliding eigenvalues for +-lambda_0). Under a constant
tau_h the upright is not an equilibrium; the final state is compared with `HierarchicalSMC.equilibrium`.
Writes results/figures/fig_6_2.png, fig_6_3.png and bench/results/fig_6_2.json."""

import json
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from singletrack.analysis.plots import save_figure
from singletrack.models.rider_bicycle import rider_bicycle, steering_angle_from_input
from singletrack.mpc.balance import HierarchicalSMC, HSMCOptions
from singletrack.mpc.simulation import Disturbance, simulate

ROOT = Path(__file__).resolve().parents[1]
X0 = [0.21, 0.0, 0.087, 0.0]


def run(gamma, tau, switching=False, t_final=20.0):
    m = rider_bicycle()
    c = HierarchicalSMC(m, HSMCOptions(gamma=gamma, switching=switching))
    return simulate(m, c, X0, t_final, 1e-3, disturbance=Disturbance(control=lambda t, x: np.array([0.0, tau(t)])))


def main() -> dict:
    out = {}
    rng = np.random.default_rng(0)
    levels = rng.uniform(-5, 5, 10)
    cases = {"fig_6_2": (3.0, lambda t: 3.0), "fig_6_3": (10.0, lambda t: float(levels[min(int(t // 5), 9)]))}
    for name, (gamma, tau) in cases.items():
        fig = Figure(figsize=(10, 8))
        axs = [fig.add_subplot(4, 1, i + 1) for i in range(4)]
        for label, g in (("with NDOB", gamma), ("without NDOB", None)):
            ds = run(g, tau)
            t = ds.time.values
            phi = steering_angle_from_input(ds.u.values)
            tail = t > t[-1] - 2
            out[f"{name}_{label.replace(' ', '_')}"] = {
                "termination": str(ds.attrs["termination"]),
                "max_abs_phi_b_deg": float(np.degrees(np.nanmax(np.abs(ds.phi_b.values)))),
                "final_phi_b_deg": float(np.degrees(ds.phi_b.values[-1])),
                "final_phi_h_deg": float(np.degrees(ds.phi_h.values[-1])),
                "max_abs_steer_deg": float(np.degrees(np.nanmax(np.abs(phi)))),
                "final_d_hat": float(ds.info_d_hat.values[-1]) if g is not None else None,
                "rms_steer_tail_deg": float(np.degrees(np.sqrt(np.nanmean(phi[tail] ** 2))))}
            axs[0].plot(t, np.degrees(ds.phi_b.values), label=label)
            axs[1].plot(t, np.degrees(ds.phi_h.values), label=label)
            axs[2].plot(t, np.degrees(phi), label=label)
            if g is not None:
                axs[3].plot(ds.control_time.values, ds.info_d_hat.values, label="estimate")
                axs[3].plot(t, ds.dist_u_tau_h.values, "k--", label="tau_h")
        for ax, lab in zip(axs, ("phi_b (deg)", "phi_h (deg)", "steer phi (deg)", "tau_h (N m)")):
            ax.set_ylabel(lab)
            ax.legend(fontsize=7)
        axs[3].set_xlabel("t (s)")
        save_figure(fig, ROOT / "results" / "figures" / f"{name}.png")
    ds = run(3.0, lambda t: 3.0, switching=True, t_final=10.0)
    x = np.c_[ds.phi_b.values, ds.dphi_b.values, ds.phi_h.values, ds.dphi_h.values]
    s1, s2 = 0.4 * x[:, 0] + x[:, 1], x[:, 2] + x[:, 3]
    t = ds.time.values
    lam = ds.info_lam.values
    w = (ds.control_time.values > 0.1) & (ds.control_time.values < 0.6)
    sel = (t > 0.1) & (t < 0.6)
    c = HierarchicalSMC(rider_bicycle(), HSMCOptions(gamma=3.0, switching=False))
    out["switching_6_13_gamma3"] = {
        "termination": str(ds.attrs["termination"]), "termination_time": float(ds.attrs["termination_time"]),
        "switches_per_second_0.1_0.6s": float(np.count_nonzero(np.diff(lam[w])) / 0.5),
        "rms_s1_0.1_0.6s": float(np.sqrt(np.mean(s1[sel] ** 2))), "rms_s2_0.1_0.6s": float(np.sqrt(np.mean(s2[sel] ** 2))),
        "phi_b_deg_at_0.1_0.5_1.0s": [float(np.degrees(x[np.searchsorted(t, tt), 0])) for tt in (0.1, 0.5, 1.0)],
        "sliding_eigenvalues_plus_lam0": [str(complex(v)) for v in np.sort_complex(c.sliding_eigenvalues())],
        "sliding_eigenvalues_minus_lam0": [str(complex(v)) for v in np.sort_complex(c.sliding_eigenvalues(-0.4))]}
    xe = c.equilibrium(3.0)
    q = dict(zip(rider_bicycle().parameter_names, rider_bicycle().p_default))
    u_e = -(q["m"] + q["m_h"]) * q["g"] * q["h_b"] * math.sin(xe[0])      # bicycle row of (6.3) at rest
    out["constant_tau_h_equilibrium_deg"] = {"phi_b": float(np.degrees(xe[0])), "phi_h": float(np.degrees(xe[2])),
                                             "steer_deg": float(np.degrees(steering_angle_from_input(u_e)))}
    (ROOT / "bench" / "results").mkdir(exist_ok=True)
    (ROOT / "bench" / "results" / "fig_6_2.json").write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
