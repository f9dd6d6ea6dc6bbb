"""Per-step overhead of `simulate` against a bare RK4 loop in the same process.

Baseline: a Python loop that only evaluates the model's RK4 step Function
(through the casadi buffer API, as `simulate` does) and stores the state.
The ratio simulate / baseline is the price of sample-and-hold, noise,
NaN checks, the controller call and the Dataset assembly.

Run: ``.venv/bin/python bench/simulate_overhead.py``; writes
``bench/results/simulate_overhead.json``.
"""

from __future__ import annotations

import time
from pathlib import Path

import casadi as ca
import numpy as np

from singletrack.analysis.io import save_json
from singletrack.models.core import Model
from singletrack.mpc.controller import ConstantControl
from singletrack.mpc.simulation import MeasurementNoise, simulate


def oscillator() -> Model:
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return Model.from_casadi("oscillator", x, u, ca.vertcat(x[1], -x[0] + u), state_names=["q", "v_rx"],
                             control_names=["force"], state_units=["m", "m/s"])


def chain(n: int = 12) -> Model:
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", 2)
    A = np.diag(-np.ones(n)) + np.diag(np.ones(n - 1), 1)
    xdot = ca.mtimes(ca.DM(A), x) + ca.vertcat(u, ca.SX.zeros(n - 2)) + 0.01 * ca.sin(x)
    return Model.from_casadi(f"chain{n}", x, u, xdot, state_names=[f"s{i}" for i in range(n)],
                             control_names=["a", "b"], state_units=["m/s"] * n,
                             outputs={f"acc{i}": (x[i] * x[i + 1], "m/s^2") for i in range(4)})


def bare_loop(model: Model, x0: np.ndarray, n_steps: int, dt: float) -> float:
    F = model.discretize(dt)
    xin, uin, pin = x0.astype(float).copy(), np.zeros(model.nu), model.p_default.copy()
    res = np.zeros(model.nx)
    buf, ev = F.buffer()
    for i, a in enumerate((xin, uin, pin)):
        buf.set_arg(i, memoryview(a))
    buf.set_res(0, memoryview(res))
    X = np.empty((n_steps + 1, model.nx))
    X[0] = xin
    t0 = time.perf_counter()
    for k in range(n_steps):
        ev()
        X[k + 1] = res
        xin[:] = res
    return time.perf_counter() - t0


def main() -> None:
    dt, t_final = 0.001, 20.0
    n = round(t_final / dt)
    rows = []
    for model in (oscillator(), chain()):
        x0 = np.ones(model.nx)
        base = min(bare_loop(model, x0, n, dt) for _ in range(3))
        for period in (dt, 10 * dt):
            best = None
            for _ in range(3):
                ds = simulate(model, ConstantControl(np.zeros(model.nu)), x0, t_final, dt, control_period=period,
                              noise=MeasurementNoise.dissertation(model))
                best = ds.attrs["wall_time"] if best is None else min(best, ds.attrs["wall_time"])
            row = {"model": model.name, "n_x": model.nx, "dt": dt, "control_period": period, "n_steps": n,
                   "simulate_us_per_step": 1e6 * best / n, "bare_rk4_us_per_step": 1e6 * base / n,
                   "ratio": best / base, "steps_per_second": n / best}
            rows.append(row)
            print(f"{model.name:10s} n_x={model.nx:2d} control_period={period:g}: "
                  f"{row['simulate_us_per_step']:.2f} us/step ({row['steps_per_second']:.0f} steps/s, whole call), "
                  f"bare RK4 loop {row['bare_rk4_us_per_step']:.2f} us/step, ratio {row['ratio']:.1f}")
    out = Path(__file__).resolve().parent / "results" / "simulate_overhead.json"
    save_json({"benchmark": "simulate_overhead", "rows": rows}, out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
