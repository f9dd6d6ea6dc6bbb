"""EIC lateral-row blend (sigma_blend) against the §2.6.3 measurement noise, on the R = 25 m "8".

    .venv/bin/python bench/eic_blend_scan.py

The literal input transformation (2.42) is sigma_blend -> 0. Writes bench/results/eic_blend_scan.json.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from singletrack.analysis.metrics import scenario_metrics
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.models.ch2_motorcycle import steady_turn
from singletrack.mpc.eic import EICGains, EICTracking
from singletrack.mpc.simulation import MeasurementNoise, roll_limit, simulate
from singletrack.ocp.paths import eight_25m_trajectory


def main():
    plant = motorcycle(tire="piecewise")
    reference = eight_25m_trajectory(transition_length=10.0)
    d = reference.evaluate(0.0, 2)
    speed = math.hypot(*d[1])
    x0 = steady_turn(plant, speed, plant.p_default[plant.p.index("l")] / 25.0).state
    rows = []
    for noise in (False, True):
        for blend in (0.02, 0.1, 0.3, 1.0, 10.0):
            ctrl = EICTracking(plant, reference, gains=EICGains(sigma_blend=blend))
            ds = simulate(plant, ctrl, x0, 60.0, 0.005, control_period=0.02,
                          noise=MeasurementNoise.dissertation(plant) if noise else None, seed=0,
                          integrator=IntegratorOptions("rk4", substeps=2),
                          stop_when=roll_limit(plant, 60.0))
            m = scenario_metrics(ds, reference.period)
            rows.append({"noise": noise, "sigma_blend": blend, "termination": ds.attrs["termination"],
                         "t_end_s": float(ds["time"].values[-1]), **m})
            print(f"noise={noise!s:5} sigma_blend={blend:5.2f}: {ds.attrs['termination']:10s} "
                  f"t={rows[-1]['t_end_s']:5.1f} s rms {m['rms_position_error_m']:.2f} m "
                  f"max {m['max_position_error_m']:.2f} m max lambda_fs {m['max_slip_ratio_front']:.3f}")
    out = Path(__file__).resolve().parent / "results" / "eic_blend_scan.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=2, default=str))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
