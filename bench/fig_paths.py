"""Reference scenarios of Ch. 2: numbers, a figure and the cost of one evaluation.

For `general_trajectory` (Sec. 2.5.3, Figs. 2.7-2.9), `eight_25m_trajectory`
(Figs. 2.10-2.11) and the Lissajous "8"s of eqs. (2.66)-(2.67) it prints and
stores the length, duration, speed range, curvature, lateral and longitudinal
acceleration, draws the paths and speed profiles, and times a scalar
``evaluate(t)`` (the call a controller makes once per control step).

Usage::

    .venv/bin/python bench/fig_paths.py [--out DIR] [--json FILE] [--calls N]

writes ``DIR/fig_paths.png`` (default ``results/figures``) and ``FILE``
(default ``bench/results/paths.json``).  Plots use X to the right and Y up, as
the dissertation's figures; in SAE axes (Y to the right) a right turn then
appears counter-clockwise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path as FsPath

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from singletrack.ocp.paths import (  # noqa: E402
    LissajousTrajectory,
    PathTrajectory,
    circle_trajectory,
    eight_25m_trajectory,
    general_trajectory,
)

G = 9.81


def stats(name: str, tr, n: int = 40001) -> dict:
    """Lap/duration numbers of a trajectory, sampled on n points of one lap."""
    T = tr.period if tr.period is not None else tr.duration
    t = np.linspace(0.0, T, n)
    d = tr.evaluate(t, 2)
    v = np.hypot(d[1, :, 0], d[1, :, 1])
    # lateral / longitudinal acceleration from the planar kinematics
    cross = d[1, :, 0] * d[2, :, 1] - d[1, :, 1] * d[2, :, 0]
    a_lat = cross / v
    a_lon = (d[1, :, 0] * d[2, :, 0] + d[1, :, 1] * d[2, :, 1]) / v
    out = {"name": name, "duration_s": float(T), "continuity": int(tr.continuity),
           "v_min_mps": float(v.min()), "v_max_mps": float(v.max()),
           "a_lat_max_mps2": float(np.abs(a_lat).max()), "a_lon_max_mps2": float(a_lon.max()),
           "a_lon_min_mps2": float(a_lon.min()),
           "roll_steady_max_deg": math.degrees(math.atan(float(np.abs(a_lat).max()) / G))}
    if isinstance(tr, PathTrajectory):
        s = np.linspace(0.0, tr.path.length, n)
        k = tr.path.curvature(s)
        out.update(length_m=float(tr.path.length), kappa_max_inv_m=float(np.abs(k).max()),
                   r_min_m=float(1.0 / np.abs(k).max()))
        # acceleration events: times where a_lon peaks above 50% of its maximum
        pk = (a_lon[1:-1] > a_lon[:-2]) & (a_lon[1:-1] >= a_lon[2:]) & (a_lon[1:-1] > 0.5 * a_lon.max())
        out["accel_peaks_s"] = [round(float(x), 1) for x in t[1:-1][pk]] if a_lon.max() > 1e-6 else []
    else:
        out["length_m"] = float(tr.path().length)
    return out


def time_evaluate(tr, calls: int) -> float:
    """Mean wall time of one scalar evaluate(t) (order 4) at random t, microseconds."""
    T = tr.period if tr.period is not None else tr.duration
    ts = (np.random.default_rng(0).random(calls) * T).tolist()
    tr.evaluate(ts[0])
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for t in ts:
            tr.evaluate(t)
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/figures")
    ap.add_argument("--json", default="bench/results/paths.json")
    ap.add_argument("--calls", type=int, default=5000)
    a = ap.parse_args(argv)
    cases = {
        "general_trajectory()": general_trajectory(),
        "eight_25m_trajectory()": eight_25m_trajectory(),
        "circle_trajectory(25, 8)": circle_trajectory(25.0, 8.0),
        "LissajousTrajectory.eight_2_66()": LissajousTrajectory.eight_2_66(),
        "LissajousTrajectory.agile_eight_2_67()": LissajousTrajectory.agile_eight_2_67(),
    }
    rows = []
    for name, tr in cases.items():
        r = stats(name, tr)
        r["evaluate_us"] = time_evaluate(tr, a.calls)
        rows.append(r)
        print(f"{name}: " + ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}"
                                      for k, v in r.items() if k != "name"))

    fig, ax = plt.subplots(2, 3, figsize=(15, 8), constrained_layout=True)
    for col, (name, tr) in enumerate(list(cases.items())[:2]):
        T = tr.period
        t = np.linspace(0.0, T, 4001)
        d = tr.evaluate(t, 1)
        v = np.hypot(d[1, :, 0], d[1, :, 1])
        sc = ax[0, col].scatter(d[0, :, 0], d[0, :, 1], c=v, s=2, cmap="viridis")
        ax[0, col].plot(*d[0, 0], "ko")
        ax[0, col].set(aspect="equal", xlabel="X (m)", ylabel="Y (m)", title=name)
        fig.colorbar(sc, ax=ax[0, col], label="v (m/s)")
        ax[1, col].plot(t, v)
        ax[1, col].set(xlabel="t (s)", ylabel="desired speed (m/s)", title=f"{name}: one lap")
    for name, tr in list(cases.items())[3:]:
        t = np.linspace(0.0, tr.period, 2001)
        p = tr.evaluate(t, 0)[0]
        ax[0, 2].plot(p[:, 0], p[:, 1], label=name.split(".")[1])
    ax[0, 2].set(aspect="equal", xlabel="X (m)", ylabel="Y (m)", title="eqs. (2.66), (2.67)")
    ax[0, 2].legend(fontsize=8)
    ax[1, 2].axis("off")
    os.makedirs(a.out, exist_ok=True)
    png = FsPath(a.out) / "fig_paths.png"
    fig.savefig(png, dpi=110)
    FsPath(a.json).parent.mkdir(parents=True, exist_ok=True)
    tmp = FsPath(a.json).with_suffix(".tmp")
    tmp.write_text(json.dumps(rows, indent=2))
    tmp.replace(a.json)
    print(f"wrote {png} and {a.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
