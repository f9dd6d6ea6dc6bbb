"""Benchmark: stick-slip QP/SOCP vs Algorithm 1 (Ch.4), and QP scaling.

Run:  .venv/bin/python bench/contact.py   ->  bench/results/contact.json
All timings in one process; ratios are against Algorithm 1 in the same run.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from singletrack.analysis.io import save_json
from singletrack.models.contact.beam_spring import Algorithm1Options, algorithm1, beam_network, solve_beam_spring
from singletrack.models.contact.pressure import fourier_michell, normal_pressure, patch_radii
from singletrack.models.contact.stick_slip import halfspace_compliance, solve_tangential
from singletrack.models.params import load_params

FZ = 267.0
TARGETS = (44.5, 89.0, 133.5)


def network(c=None):
    p = load_params("beam_spring")
    if c is not None:
        p = p.with_overrides(c=c)
    Lx, Ly = patch_radii(69e3, FZ)
    fm = fourier_michell(Lx, p.R_o, h=p.h)
    return beam_network(Lx, Ly, normal_pressure(Lx, Ly, FZ, fm), params=p, Fz=FZ)


def main():
    out = {}
    net = network()
    out["N"] = net.n
    res = {}
    for springs in ("linear", "nonlinear"):
        opt = Algorithm1Options(dF=44.5 / 4, E_thresh=1e-11, springs=springs)
        r = algorithm1(net, TARGETS, options=opt)
        res[springs] = r
        out[f"alg1_{springs}"] = dict(wall_time=r.wall_time, sweeps=r.sweeps.tolist(),
                                      n_stick=r.stick.sum(1).tolist(),
                                      sumF_x=r.f.sum(1)[:, 0].tolist(),
                                      stick_centroid_x=[float(net.centers[s, 0].mean()) if s.any() else None
                                                        for s in r.stick])
        print(springs, "Algorithm 1:", f"{r.wall_time:.2f} s", "stick", r.stick.sum(1), "sweeps", r.sweeps)
    solve_beam_spring(net, [10.0, 0.0])  # warm-up (cvxpy import and canonicalisation)
    qp = []
    for k, F in enumerate(TARGETS):
        ts = []
        for _ in range(3):
            s = solve_beam_spring(net, [F, 0.0])
            ts.append(s.solve_time)
        sq = solve_beam_spring(net, [F, 0.0], method="qp", cone="box")
        a = res["linear"]
        d = np.linalg.norm(s.f - a.f[k], axis=1)
        dn = np.linalg.norm(a.f[k] - res["nonlinear"].f[k], axis=1)
        row = dict(F=F, socp_time=min(ts), osqp_box_time=sq.solve_time, n_stick_socp=int(s.stick.sum()),
                   n_stick_box=int(sq.stick.sum()),
                   n_differ_alg1=int((s.stick != a.stick[k]).sum()),
                   max_force_diff_vs_alg1_N=float(d.max()),
                   max_force_diff_lin_vs_nonlin_alg1_N=float(dn.max()),
                   n_differ_lin_vs_nonlin=int((a.stick[k] != res["nonlinear"].stick[k]).sum()),
                   mu_fz_mean_N=float((net.mu * net.fz).mean()),
                   sumF_err=float(abs(s.f.sum(0)[0] - F)),
                   stick_centroid_x=float(net.centers[s.stick, 0].mean()) if s.stick.any() else None)
        qp.append(row)
        print(row)
    out["qp"] = qp
    per_snapshot_alg1 = res["linear"].wall_time / len(TARGETS)
    out["speedup_socp_vs_alg1_per_snapshot"] = per_snapshot_alg1 / np.mean([r["socp_time"] for r in qp])
    print("speed-up per snapshot:", out["speedup_socp_vs_alg1_per_snapshot"])
    # last beams to stick when approaching mu Fz
    last = []
    for F in (170.0, 180.0, 184.0):
        s = solve_beam_spring(net, [F, 0.0])
        last.append(dict(F=F, n_stick=int(s.stick.sum()),
                         centroid=net.centers[s.stick].mean(0).tolist() if s.stick.any() else None))
    out["approach_full_slip"] = last
    print(last)
    # scaling
    scale = []
    for c in (0.2e-2 * np.sqrt(591 / 2000), 0.2e-2 * np.sqrt(591 / 10000)):
        n2 = network(c)
        t0 = time.perf_counter()
        s = solve_beam_spring(n2, [89.0, 0.0])
        wall = time.perf_counter() - t0
        t1 = time.perf_counter()
        sq = solve_beam_spring(n2, [89.0, 0.0], method="qp", cone="box")
        scale.append(dict(N=n2.n, socp_time=s.solve_time, socp_wall=wall, status=s.status.value,
                          osqp_box_time=sq.solve_time, osqp_status=sq.status.value))
        print(scale[-1])
    out["scaling"] = scale
    # Cattaneo-Mindlin at N ~ 1000
    a, n = 1e-3, 36
    h = 2 * a / n
    xs = (np.arange(n) - n / 2 + 0.5) * h
    X, Y = np.meshgrid(xs, xs)
    m = X ** 2 + Y ** 2 < a * a
    cen = np.column_stack([X[m], Y[m]])
    fz = np.sqrt(1 - (cen ** 2).sum(1) / a ** 2)
    fz *= 10.0 / fz.sum()
    t0 = time.perf_counter()
    C = halfspace_compliance(cen, (h / 2, h / 2), 1e9, 0.0)
    tc = time.perf_counter() - t0
    cm = dict(N=len(cen), compliance_time=tc)
    for meth in ("qp", "lcp"):
        r = solve_tangential(C, fz, 0.5, Q=[0.5 * 0.5 * 10.0, 0.0], method=meth)
        cm[f"{meth}_time"] = r.solve_time
        cm[f"{meth}_iterations"] = r.iterations
    out["cattaneo_mindlin"] = cm
    print(cm)
    path = Path(__file__).resolve().parent / "results" / "contact.json"
    save_json(out, path)
    print("wrote", path)


if __name__ == "__main__":
    main()
