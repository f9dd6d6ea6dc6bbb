"""Fig. 3.8: energy-shaping gyro balance (3.24)-(3.26), b = 1, k2 = 1 as in the text; k1 and x1^d = 2 deg
are assumed (k1 = 0.01 from the time-scale argument of `GyroEnergyShaping.loop_rates`; k1 = 1 is run too
for comparison), on the full velocity-input model (3.14)-(3.15) and on (3.20), from 3 deg at rest.
Flywheel speed and I_wy are assumptions of `GyroAssumptions` (6000 rpm, I_wy = I_wx).
Writes results/figures/fig_3_8.png, bench/results/fig_3_8.json."""

import json
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from singletrack.analysis.plots import save_figure
from singletrack.models.core import IntegratorOptions
from singletrack.models.gyro_bicycle import gyro_bicycle
from singletrack.mpc.balance import GyroEnergyShaping, GyroOptions
from singletrack.mpc.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]


def main() -> dict:
    out = {}
    fig = Figure(figsize=(10, 6))
    ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    for k1 in (0.01, 1.0):
        for form in ("velocity", "simplified"):
            m = gyro_bicycle(form=form)
            c = GyroEnergyShaping(m, GyroOptions(k1=k1))
            ds = simulate(m, c, [math.radians(3.0), 0.0, 0.0], 60.0, 2e-3, integrator=IntegratorOptions(substeps=2))
            t = ds.time.values
            last = t > 50
            phi = np.degrees(ds.phi_b.values)
            pw = np.degrees(np.arcsin(np.clip(ds.s_w.values, -1, 1)))
            V = ds.info_V.values
            i20 = np.searchsorted(ds.control_time.values, 20.0)
            out[f"{form}_k1_{k1:g}"] = {
                "amplitude_last10s_deg": float(np.max(np.abs(phi[last]))), "target_deg": 2.0,
                "pivot_amplitude_last10s_deg": float(np.max(np.abs(pw[last]))),
                "V0": float(V[0]), "V_20s": float(V[i20]), "V_end": float(V[-1]), "L": c.L, "alpha": c.alpha,
                "loop_rates_3deg": c.loop_rates(math.radians(3.0)), "clip_counts": ds.attrs.get("clip_counts", "")}
            if k1 == 0.01:
                ax1.plot(t, phi, label=form)
                ax2.plot(t, pw, label=form)
    ax1.set_ylabel("phi_b (deg)")
    ax2.set_ylabel("phi_w (deg)")
    ax2.set_xlabel("t (s)")
    ax1.set_title("k1 = 0.01, k2 = 1, b = 1, x1^d = 2 deg")
    ax1.legend()
    save_figure(fig, ROOT / "results" / "figures" / "fig_3_8.png")
    (ROOT / "bench" / "results").mkdir(exist_ok=True)
    (ROOT / "bench" / "results" / "fig_3_8.json").write_text(json.dumps(out, indent=1, default=str))
    print(json.dumps(out, indent=1, default=str))
    return out


if __name__ == "__main__":
    main()
