"""Scan the EIC gains on steady circles: which (external pole, internal frequency) keep the loop stable.

    .venv/bin/python bench/eic_gain_scan.py

Writes bench/results/eic_gain_scan.json. Each run: the plant (piecewise tires) starts on the
steady turn of the circle with a 0.5 m lateral offset and tracks it for 20 s at 50 Hz.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from singletrack.models import IntegratorOptions, motorcycle
from singletrack.models.ch2_motorcycle import steady_turn
from singletrack.mpc.eic import EICGains, EICTracking
from singletrack.mpc.simulation import simulate
from singletrack.ocp.paths import circle_trajectory


def main():
    plant = motorcycle(tire="piecewise")
    l = plant.p_default[plant.p.index("l")]
    rows = []
    for radius, speed in ((25.0, 8.0), (40.0, 12.0), (100.0, 20.0)):
        x0 = steady_turn(plant, speed, l / radius).state.copy()
        x0[1] += 0.5
        for pole in (0.3, 0.5, 0.8):
            for freq in (2.0, 3.0, 4.0, 5.0):
                t0 = time.perf_counter()
                ctrl = EICTracking(plant, circle_trajectory(radius, speed), gains=EICGains(external_pole=pole,
                                                                              internal_frequency=freq))
                ds = simulate(plant, ctrl, x0, 20.0, 0.005, control_period=0.02,
                              integrator=IntegratorOptions("rk4", substeps=2),
                              stop_when=lambda t, x: "fall" if abs(x[3]) > 1.0 else None)
                e = ds["info_position_error"].values
                rows.append({"radius_m": radius, "speed_m_s": speed, "external_pole": pole,
                             "internal_frequency": freq, "stable": ds.attrs["termination"] == "completed",
                             "final_error_m": float(e[-1]), "max_error_m": float(e.max()),
                             "wall_time_s": time.perf_counter() - t0})
                r = rows[-1]
                print(f"R={radius:5.0f} v={speed:4.0f} pole={pole:.1f} w_int={freq:.0f}: "
                      f"{'stable' if r['stable'] else 'FALLS '} final {r['final_error_m']:.3f} m "
                      f"max {r['max_error_m']:.2f} m")
    out = Path(__file__).resolve().parent / "results" / "eic_gain_scan.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
