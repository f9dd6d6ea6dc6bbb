"""Measure the foundation's acceptance numbers and the model's evaluation cost.

Prints a table and writes ``bench/results/model_checks.json``.  Every number
quoted in docs/reproduction.md and in the issue notes comes from this script:

    .venv/bin/python bench/model_checks.py

Timings are reported as ratios against a baseline measured in the same
process (a trivial CasADi Function call), because the machines are shared.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import casadi as ca
import numpy as np

from singletrack.models import IntegratorOptions, load_params, motorcycle, whipple_benchmark
from singletrack.models.ch2_motorcycle import motorcycle_state, steady_turn
from singletrack.models.tires import PiecewiseLinearLaw

RESULTS = Path(__file__).resolve().parent / "results"


def _time_per_call(fn, n=2000):
    fn()
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n


def energy_drift():
    p = dataclasses.replace(load_params("motorcycle"), C_d=0.0)
    model = motorcycle(p, tire="none")
    x0 = motorcycle_state(phi_b=0.2, dphi_b=0.1, v_rx=12.0, v_ry=0.3, sigma=0.05)
    t = np.linspace(0, 10, 201)
    integ = model.integrator(t, IntegratorOptions(method="cvodes", abstol=1e-13, reltol=1e-13))
    xs = np.vstack([x0, np.array(integ(x0=x0, p=np.concatenate([[0, 0, 0], model.p_default]))["xf"]).T])
    E = model.outputs(xs, np.zeros(3))["energy"]
    return {"relative_energy_drift_10s": float(np.abs(E - E[0]).max() / abs(E[0])),
            "roll_range_rad": float(np.ptp(xs[:, 3]))}


def mirror(n=1000, seed=0):
    rng = np.random.default_rng(seed)
    out = {}
    for kind in ("piecewise", "smooth", "coupled"):
        m = motorcycle(tire=kind)
        xs = np.column_stack([rng.uniform(-100, 100, n), rng.uniform(-100, 100, n), rng.uniform(-4, 4, n),
                              rng.uniform(-1.2, 1.2, n), rng.uniform(-3, 3, n), rng.uniform(0, 60, n),
                              rng.uniform(-5, 5, n), rng.uniform(-0.8, 0.8, n)])
        us = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-0.8, 0.8, n), rng.uniform(-0.8, 0.8, n)])
        lhs = m.rhs(m.mirror.state(xs), m.mirror.control(us))
        rhs = m.mirror.state(m.rhs(xs, us))
        out[kind] = float(np.abs(lhs - rhs).max() / np.abs(rhs).max())
    return out


def steady_turns():
    p = load_params("motorcycle")
    rows = []
    for v, s in ((8.0, 0.1), (12.0, 0.05), (20.0, 0.02), (25.0, -0.02)):
        rigid = steady_turn(motorcycle(p), v, s)
        equal = steady_turn(motorcycle(dataclasses.replace(p, I_yy=p.I_zz)), v, s)
        psid = s * v / p.l
        from scipy.optimize import brentq

        def F(phi):  # (2.54), a_ry = 0
            return (p.g * (np.tan(phi) + p.l_b * p.l_t * psid * np.cos(p.xi) / (p.h_b * v))
                    - (1 - p.h_b * psid * np.sin(phi) / v) * psid * v)

        phi_254 = brentq(F, -1.4, 1.4, xtol=1e-15)
        rows.append({"v_rx": v, "sigma": s, "phi_2_54_deg": np.degrees(phi_254),
                     "phi_model_Iyy_eq_Izz_deg": np.degrees(equal.phi_b),
                     "phi_model_table_inertia_deg": np.degrees(rigid.phi_b),
                     "v_ry_m_s": rigid.v_ry, "lambda_rs": rigid.lambda_rs})
    return rows


def smooth_tire():
    law = PiecewiseLinearLaw(41504.0, 0.1, 0.5, 0.8)
    x = np.union1d(np.linspace(-1, 1, 200001), [-0.5, -0.1, 0, 0.1, 0.5])
    return [{"sharpness": b, "max_error_N": float(np.abs(law.smooth_force(x, b) - law.force(x)).max()),
             "bound_N": float(law.error_bound(b))} for b in (10.0, 100.0, 1e3, 1e4)]


def whipple():
    bike = whipple_benchmark()
    c = bike.critical_speeds()
    return {"weave_speed": c.weave, "capsize_speed": c.capsize,
            "weave_error_vs_published": c.weave - 4.29238253634111,
            "capsize_error_vs_published": c.capsize - 6.02426201538837}


def timings():
    x = ca.SX.sym("x")
    baseline = ca.Function("baseline", [x], [x + 1])
    t_base = _time_per_call(lambda: baseline(1.0))
    out = {"baseline_call_us": t_base * 1e6}
    xs = motorcycle_state(phi_b=0.3, dphi_b=0.1, v_rx=14, v_ry=-0.2, sigma=0.06)
    us = np.array([0.05, 0.02, -0.01])
    for kind in ("piecewise", "smooth", "coupled"):
        t0 = time.perf_counter()
        m = motorcycle(tire=kind)
        build = time.perf_counter() - t0
        f = m.f
        jac = ca.Function("J", [m.x.sym, m.u.sym, m.p.sym],
                          [ca.jacobian(m.f(m.x.sym, m.u.sym, m.p.sym), ca.vertcat(m.x.sym, m.u.sym))])
        t_f = _time_per_call(lambda: f(xs, us, m.p_default))
        t_j = _time_per_call(lambda: jac(xs, us, m.p_default))
        out[kind] = {"build_s": build, "rhs_us": t_f * 1e6, "rhs_over_baseline": t_f / t_base,
                     "jacobian_us": t_j * 1e6, "jacobian_over_rhs": t_j / t_f, "n_instructions": f.n_instructions()}
    return out


def main():
    results = {"energy": energy_drift(), "mirror_max_relative_violation": mirror(), "steady_turns": steady_turns(),
               "smooth_tire": smooth_tire(), "whipple": whipple(), "timings": timings()}
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / "model_checks.json"
    path.write_text(json.dumps(results, indent=2, default=float))
    print(json.dumps(results, indent=2, default=float))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
