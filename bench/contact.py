"""Benchmark: stick-slip SOCP/QP vs Algorithm 1 (Ch.4), scaling, Cattaneo-Mindlin.

Run:  .venv/bin/python bench/contact.py   ->  bench/results/contact.json
All timings in one process; ratios are against Algorithm 1 in the same run.
Solver times are the minimum of ``REPEAT`` calls (the machine is shared).

Sections
--------
1. Algorithm 1 (printed; linear and nonlinear springs; the aligned-flow variant)
   at F_fx = 44.5, 89, 133.5 N on the N = 591 network.
2. The disc SOCP (default: semismooth Newton, KKT-certified; also Clarabel +
   Newton polish, and raw cvxpy) and OSQP (box) on the same snapshots; KKT
   diagnostics of both states (why Algorithm 1 differs).
3. Path dependence of Algorithm 1 (a coarser load ramp).
4. Network scaling, N ~ 2000 and ~ 10000.
5. Cattaneo-Mindlin on a Hertz pressure (N ~ 1000 and larger): dense LCP/QP,
   projected CG with the dense matrix and with the FFT operator.
6. Remark 4.2: tilted P_n and the location of the last stick beams.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from singletrack.analysis.io import save_json
from singletrack.models.contact.algorithm1 import Algorithm1Options, algorithm1
from singletrack.models.contact.beam_spring import beam_network, network_kkt, solve_beam_spring
from singletrack.models.contact.halfspace import grid_compliance, halfspace_compliance
from singletrack.models.contact.pressure import fourier_michell, normal_pressure, patch_radii, tilted_pressure
from singletrack.models.contact.tangential import solve_tangential
from singletrack.models.params import load_params

FZ = 267.0
TARGETS = (44.5, 89.0, 133.5)
REPEAT = 5


def network(c=None, kappa=0.0):
    p = load_params("beam_spring")
    if c is not None:
        p = p.with_overrides(c=c)
    Lx, Ly = patch_radii(69e3, FZ)
    fm = fourier_michell(Lx, p.R_o, h=p.h)
    pn = normal_pressure(Lx, Ly, FZ, fm)
    if kappa:
        pn = tilted_pressure(pn, Lx, kappa)
    return beam_network(Lx, Ly, pn, params=p, Fz=FZ)


def best_of(fn, repeat=REPEAT):
    best, out = np.inf, None
    for _ in range(repeat):
        out = fn()
        best = min(best, out.solve_time_s)
    return best, out


def hertz_grid(n, a=1e-3, P=10.0):
    h = 2 * a / n
    xs = (np.arange(n) - n / 2 + 0.5) * h
    X, Y = np.meshgrid(xs, xs)
    m = X ** 2 + Y ** 2 < a * a
    cen = np.column_stack([X[m], Y[m]])
    fz = np.sqrt(1 - (cen ** 2).sum(1) / a ** 2)
    return cen, h, fz * (P / fz.sum()), a, P


def main():
    import os

    out = {"load_average_start": list(os.getloadavg())}
    net = network()
    out["N"] = net.n

    # 1. Algorithm 1
    res = {}
    for key, kw in (("linear", dict(springs="linear")), ("nonlinear", dict(springs="nonlinear")),
                    ("aligned", dict(springs="linear", flow="aligned"))):
        opt = Algorithm1Options(dF=44.5 / 4, E_thresh=1e-11, **kw)
        r = algorithm1(net, TARGETS, options=opt)
        res[key] = r
        out[f"alg1_{key}"] = dict(wall_time=r.solve_time_s, sweeps=r.sweeps.tolist(),
                                  n_stick=r.stick.sum(1).tolist(),
                                  sumF_x=r.f.sum(1)[:, 0].tolist(),
                                  stick_centroid_x=[float(net.centers[s, 0].mean()) if s.any() else None
                                                    for s in r.stick])
        print(f"Algorithm 1 ({key}): {r.solve_time_s:.2f} s, stick {r.stick.sum(1)}, sweeps {r.sweeps}")

    # 2. SOCP / QP on the same snapshots
    solve_beam_spring(net, [10.0, 0.0])  # warm-up (imports)
    rows = []
    a = res["linear"]
    for k, F in enumerate(TARGETS):
        t_socp, s = best_of(lambda F=F: solve_beam_spring(net, [F, 0.0]))
        t_box, sq = best_of(lambda F=F: solve_beam_spring(net, [F, 0.0], method="qp", cone="box"))
        t_cl, scl = best_of(lambda F=F: solve_beam_spring(net, [F, 0.0], solver="clarabel"))
        t_cvx, sc = best_of(lambda F=F: solve_beam_spring(net, [F, 0.0], solver="cvxpy", polish=False), 2)
        kq = network_kkt(net, [F, 0.0], s.w, s.f, s.stick)
        ka = network_kkt(net, [F, 0.0], a.w[k], a.f[k], a.stick[k])
        fp = algorithm1(net, [F], options=Algorithm1Options(dF=F, E_thresh=1e-11), initial=(s.w, s.stick))
        extra = s.stick & ~a.stick[k]
        al = res["aligned"]
        row = dict(F=F, socp_time=t_socp, socp_iterations=s.iterations, clarabel_polish_time=t_cl,
                   osqp_box_time=t_box, cvxpy_unpolished_time=t_cvx,
                   n_stick_socp=int(s.stick.sum()), n_stick_clarabel_polish=int(scl.stick.sum()),
                   n_stick_cvxpy_unpolished=int(sc.stick.sum()),
                   n_stick_box=int(sq.stick.sum()), socp_kkt_residual=s.kkt_residual,
                   n_stick_alg1=int(a.stick[k].sum()), n_differ_alg1=int((s.stick != a.stick[k]).sum()),
                   n_differ_alg1_aligned=int((s.stick != al.stick[k]).sum()),
                   max_force_diff_vs_alg1_N=float(np.linalg.norm(s.f - a.f[k], axis=1).max()),
                   max_force_diff_vs_alg1_aligned_N=float(np.linalg.norm(s.f - al.f[k], axis=1).max()),
                   max_force_diff_lin_vs_nonlin_alg1_N=float(np.linalg.norm(a.f[k] - res["nonlinear"].f[k],
                                                                            axis=1).max()),
                   n_differ_lin_vs_nonlin=int((a.stick[k] != res["nonlinear"].stick[k]).sum()),
                   sumF_err_socp=float(abs(s.f.sum(0)[0] - F)), sumF_err_alg1=float(abs(a.f[k].sum(0)[0] - F)),
                   qp_kkt=dict(equilibrium=kq.equilibrium, coulomb_excess=kq.coulomb_excess,
                               max_misalignment_deg=float(np.degrees(np.nanmax(kq.misalignment))),
                               energy=kq.energy),
                   alg1_kkt=dict(equilibrium=ka.equilibrium, coulomb_excess=ka.coulomb_excess,
                                 max_misalignment_deg=float(np.degrees(np.nanmax(ka.misalignment))),
                                 energy=ka.energy),
                   qp_ratio_on_alg1_extra_slips=[float(kq.ratio[extra].min()), float(kq.ratio[extra].max())]
                   if extra.any() else None,
                   alg1_from_qp_state=dict(sweeps=int(fp.sweeps[0]),
                                           n_flagged=int((fp.stick[0] != s.stick).sum()),
                                           max_dw=float(np.abs(fp.w[0] - s.w).max())),
                   stick_centroid_x=float(net.centers[s.stick, 0].mean()) if s.stick.any() else None)
        rows.append(row)
        print({k_: v for k_, v in row.items() if not isinstance(v, dict)})
    out["qp"] = rows
    per_snapshot_alg1 = res["linear"].solve_time_s / len(TARGETS)
    out["alg1_per_snapshot_s"] = per_snapshot_alg1
    out["speedup_socp_vs_alg1_per_snapshot"] = per_snapshot_alg1 / np.mean([r["socp_time"] for r in rows])
    out["speedup_osqp_box_vs_alg1_per_snapshot"] = per_snapshot_alg1 / np.mean([r["osqp_box_time"] for r in rows])
    out["speedup_clarabel_polish_vs_alg1_per_snapshot"] = per_snapshot_alg1 / np.mean(
        [r["clarabel_polish_time"] for r in rows])
    # the whole ramp of Algorithm 1 (it needs the intermediate steps) vs three independent solves
    out["speedup_socp_vs_alg1_whole_ramp"] = res["linear"].solve_time_s / sum(r["socp_time"] for r in rows)
    print("speed-up per snapshot: SOCP", out["speedup_socp_vs_alg1_per_snapshot"],
          "OSQP box", out["speedup_osqp_box_vs_alg1_per_snapshot"])

    # 3. path dependence of Algorithm 1's fixed point
    r = algorithm1(net, TARGETS, options=Algorithm1Options(dF=44.5, E_thresh=1e-11))
    out["alg1_coarse_ramp"] = dict(dF=44.5, n_stick=r.stick.sum(1).tolist(),
                                   n_differ_vs_fine_ramp=[int((r.stick[k] != a.stick[k]).sum()) for k in range(3)],
                                   wall_time=r.solve_time_s)
    print("Algorithm 1, dF = 44.5 N:", out["alg1_coarse_ramp"])

    last = []
    for F in (170.0, 180.0, 184.0):
        s = solve_beam_spring(net, [F, 0.0])
        last.append(dict(F=F, n_stick=int(s.stick.sum()),
                         centroid=net.centers[s.stick].mean(0).tolist() if s.stick.any() else None))
    out["approach_full_slip"] = last

    # 4. scaling
    scale = []
    for c in (0.2e-2 * np.sqrt(591 / 2000), 0.2e-2 * np.sqrt(591 / 10000)):
        n2 = network(c)
        t_s, s = best_of(lambda n2=n2: solve_beam_spring(n2, [89.0, 0.0]), 2)
        t_q, sq = best_of(lambda n2=n2: solve_beam_spring(n2, [89.0, 0.0], method="qp", cone="box"), 2)
        scale.append(dict(N=n2.n, socp_time=t_s, socp_iterations=s.iterations, socp_status=s.status.value,
                          socp_kkt_residual=s.kkt_residual,
                          n_stick=int(s.stick.sum()), osqp_box_time=t_q, osqp_status=sq.status.value))
        print(scale[-1])
    out["scaling"] = scale

    # 5. Cattaneo-Mindlin
    cms = []
    G, nu, mu = 1e9, 0.0, 0.5
    for n in (36, 100, 200):
        cen, h, fz, a_r, P = hertz_grid(n)
        row = dict(N=len(cen))
        t0 = time.perf_counter()
        Cg = grid_compliance(cen, h, G, nu)
        row["fft_build_time"] = time.perf_counter() - t0
        dense = len(cen) <= 2000
        if dense:
            t0 = time.perf_counter()
            C = halfspace_compliance(cen, (h / 2, h / 2), G, nu)
            row["dense_build_time"] = time.perf_counter() - t0
        for ratio in (0.3, 0.7):
            Q = [ratio * mu * P, 0.0]
            delta = 3 * mu * P * (2 - nu) / (16 * G * a_r) * (1 - (1 - ratio) ** (2 / 3))
            t_f, sf = best_of(lambda Cg=Cg, fz=fz, Q=Q: solve_tangential(Cg, fz, mu, Q=Q, method="cg"))
            d = dict(cg_fft_time=t_f, cg_fft_iterations=sf.iterations, kkt=sf.kkt_residual,
                     c_over_a_err=float(np.sqrt(sf.stick.sum() * h * h / np.pi) / a_r / (1 - ratio) ** (1 / 3) - 1),
                     shift_err=float(sf.shift[0] / delta - 1), sumF_err=float(abs(sf.f[:, 0].sum() - Q[0])))
            if dense:
                t_d, sd = best_of(lambda C=C, fz=fz, Q=Q: solve_tangential(C, fz, mu, Q=Q, method="cg"), 3)
                t_l, sl = best_of(lambda C=C, fz=fz, Q=Q: solve_tangential(C, fz, mu, Q=Q, method="lcp"), 1)
                t_q, sq = best_of(lambda C=C, fz=fz, Q=Q: solve_tangential(C, fz, mu, Q=Q, method="qp"), 1)
                d.update(cg_dense_time=t_d, lcp_time=t_l, osqp_time=t_q,
                         n_differ_cg_vs_lcp=int((sf.stick != sl.stick).sum()),
                         n_differ_osqp_vs_lcp=int((sq.stick != sl.stick).sum()),
                         max_force_diff_cg_vs_lcp=float(np.abs(sf.f - sl.f).max() / fz.max()))
            row[f"ratio_{ratio}"] = d
        cms.append(row)
        print(row)
    out["cattaneo_mindlin"] = cms

    # 6. Remark 4.2: tilted P_n
    tilt = []
    for kappa in (0.0, 0.1, 0.2, -0.2):
        nk = network(kappa=kappa)
        rowk = dict(kappa=kappa)
        for F in (133.5, 170.0, 180.0):
            s = solve_beam_spring(nk, [F, 0.0])
            rowk[str(F)] = dict(n_stick=int(s.stick.sum()),
                                stick_centroid_x_over_Lx=float(nk.centers[s.stick, 0].mean() / nk.Lx)
                                if s.stick.any() else None)
        tilt.append(rowk)
        print(rowk)
    out["tilted_pressure"] = tilt

    out["load_average_end"] = list(os.getloadavg())
    path = Path(__file__).resolve().parent / "results" / "contact.json"
    save_json(out, path)
    print("wrote", path)


if __name__ == "__main__":
    main()
