"""The reachability method of TOPP (ours): controllable sets and a greedy forward pass.

toppra's scheme (Pham & Pham 2018): a backward pass computes the upper end
of the controllable sets ``K_i`` and a greedy forward pass takes the
largest admissible ``a_i`` that keeps ``b_{i+1}`` in ``K_{i+1}``.  Each
stage is solved in closed form on the (a, b) plane with the *exact*
ellipse: the largest ``b`` from which braking along the line
``b + 2 D a = hi`` stays inside the half ellipse
``a >= a0 - c b - A sqrt(1 - (r b)^2)`` is the larger root of
``(k^2 + D'^2 r^2) b^2 - 2 k H b + H^2 - D'^2 = 0``
(``k = 1 - 2 D c``, ``H = hi - 2 D a0``, ``D' = 2 D A``), or ``1/r`` when
``H >= k / r``.  Linear rows are one division; the maximum-velocity curve
(largest ``b`` with ``a_min(b) <= a_max(b)``) is computed vectorized for
all stages at once.  The passes are O(N) Python loops over precomputed
floats.  The greedy forward pass maximizes ``b`` pointwise; that minimizes
the discretized lap time whenever the one-step map ``b -> b + 2 D a_max(b)``
is nondecreasing.  At the apex of the exact ellipse it is not
(``a_max'(b) -> -inf`` at the tip ``b = 1/r``): the greedy profile sits on
the maximum-velocity curve with ``a = 0`` for one stage, where the convex
program dips slightly below it to accelerate earlier.  The gap is a
discretization effect that vanishes fast with the grid: measured on the
(2.66) "8", mu = 1, rest to rest, 2.0e-3 at N = 100, 1.3e-6 at N = 1000,
2.1e-8 at N = 4000 (relative lap time; toppra has the same property).

The power limit (not convex) is accepted here only.  Periodic boundaries
(flying lap) iterate the passes on ``b_0 = b_N`` to a fixed point.  The
reachability analysis also locates ``infeasible_index`` for the other two
methods (package docstring).
"""

from __future__ import annotations

import math

import numpy as np

from singletrack.errors import ConfigError
from singletrack.ocp.topp.compiled import CompiledStages
from singletrack.ocp.topp.problem import MethodOutput, TOPPProblem
from singletrack.status import SolveStatus

__all__ = ["solve_reachability"]


def _backward(comp: CompiledStages, s: np.ndarray, mvc: np.ndarray, hi_end: float) -> np.ndarray:
    """Upper ends ``hi_i`` of the controllable sets, shape (N+1,), m^2/s^2."""
    n = s.shape[0] - 1
    d = np.diff(s)
    # linear lower rows: root = q hi + p
    lin = []
    for l0, l1 in comp.lin_lo:
        k = 1.0 + 2.0 * d * l1[:-1]
        # k <= 0 (a steep side on a coarse grid): braking along the line b + 2 ds a = hi never leaves
        # the half plane from above, so the row does not restrict b from above (l0 <= 0 for the rows we build)
        pos = k > 0
        kk = np.where(pos, k, 1.0)
        q = np.where(pos, 1.0 / kk, 0.0)
        p = np.where(pos, -2.0 * d * l0[:-1] / kk, np.inf)
        lin.append((q.tolist(), p.tolist()))
    ell = []
    for a0, c, A, r in comp.ell_lo:
        k = 1.0 - 2.0 * d * c[:-1]
        if not (k > 0).all():
            raise ConfigError("grid too coarse for the drag term of an ellipse (1 - 2 ds c <= 0); refine the grid")
        D = 2.0 * d * A[:-1]
        rr = r[:-1]
        Q = k * k + D * D * rr * rr
        with np.errstate(divide="ignore"):
            kr = np.where(rr > 0, k / np.where(rr > 0, rr, 1.0), np.inf)
        ell.append(((2.0 * d * a0[:-1]).tolist(), k.tolist(), D.tolist(), rr.tolist(), (rr * rr).tolist(),
                    Q.tolist(), (1.0 / Q).tolist(), kr.tolist()))
    mv = mvc.tolist()
    hi = [0.0] * (n + 1)
    h = min(hi_end, mv[n])
    hi[n] = h
    sqrt = math.sqrt
    inf = math.inf
    for i in range(n - 1, -1, -1):
        best = mv[i]
        for q, p in lin:
            x = q[i] * h + p[i]
            if x < best:
                best = x
        for da0, k, D, r, r2, Q, iQ, kr in ell:
            H = h - da0[i]
            if H >= kr[i]:
                continue  # braking from the ellipse's top lands below hi: no restriction beyond the cap
            ri = r[i]
            if ri == 0.0:
                x = (H + D[i]) / k[i]
            else:
                ki, Di = k[i], D[i]
                disc = Q[i] - r2[i] * H * H
                x = (ki * H + Di * sqrt(disc if disc > 0.0 else 0.0)) * iQ[i] if H > -Di else -inf
            if x < best:
                best = x
        if best < 0.0:
            best = -1.0  # not controllable at all
        hi[i] = best
        h = best if best > 0.0 else 0.0
    return np.array(hi)


def _forward(comp: CompiledStages, s: np.ndarray, hi: np.ndarray, b0: float) -> tuple[np.ndarray, np.ndarray]:
    """Greedy pass from ``b0``: largest admissible ``a_i`` keeping ``b_{i+1} <= hi_{i+1}``."""
    n = s.shape[0] - 1
    d2 = (2.0 * np.diff(s)).tolist()
    up_lin = [(u0.tolist(), u1.tolist()) for u0, u1 in comp.lin_up]
    up_ell = [(a0.tolist(), c.tolist(), A.tolist(), r.tolist()) for a0, c, A, r in comp.ell_up]
    up_pow = [(p.tolist(), c.tolist()) for p, c in comp.power]
    hl = hi.tolist()
    b = [0.0] * (n + 1)
    a = [0.0] * (n + 1)
    b[0] = x = b0
    sqrt = math.sqrt
    for i in range(n):
        di = d2[i]
        am = (hl[i + 1] - x) / di
        for u0, u1 in up_lin:
            y = u0[i] + u1[i] * x
            if y < am:
                am = y
        for a0, c, A, r in up_ell:
            rb = r[i] * x
            t = 1.0 - rb * rb
            y = a0[i] - c[i] * x + A[i] * sqrt(t if t > 0.0 else 0.0)
            if y < am:
                am = y
        if x > 0.0:
            for p, c in up_pow:
                y = p[i] / sqrt(x) - c[i] * x
                if y < am:
                    am = y
        a[i] = am
        x = x + di * am
        if x < 0.0:
            x = 0.0
        b[i + 1] = x
    a[n] = a[n - 1]
    return np.array(b), np.array(a)


def _brake_from(comp: CompiledStages, s: np.ndarray, mvc: np.ndarray, b0: float, b_end: float | None):
    """Maximum braking from ``b0``: the first grid point where it leaves the feasible set (or N)."""
    n = s.shape[0] - 1
    d2 = 2.0 * np.diff(s)
    b = np.zeros(n + 1)
    a = np.zeros(n + 1)
    b[0] = b0
    for i in range(n):
        if b[i] > mvc[i] * (1.0 + 1e-9) + 1e-12:
            return i, b, a
        amin = float(comp.amin(np.array([b[i]]), slice(i, i + 1))[0])
        amax = float(comp.amax(np.array([b[i]]), slice(i, i + 1))[0])
        if not np.isfinite(amin):
            amin = amax  # nothing limits braking from below: cannot say more
        a[i] = amin
        b[i + 1] = max(b[i] + d2[i] * amin, 0.0)
    return n, b, a  # arrived inside the MVC: the end speed is what it overshoots


def solve_reachability(problem: TOPPProblem) -> MethodOutput:
    """The reachability method on ``problem`` (module docstring); never raises on infeasibility."""
    comp = CompiledStages.of(problem.stages)
    s = problem.s
    n = problem.n
    mvc, ok0 = comp.mvc()
    if not ok0.all():
        i = int(np.flatnonzero(~ok0)[0])
        return MethodOutput.failed(n, SolveStatus.INFEASIBLE, f"stage {i} is infeasible even at rest", i)
    if problem.periodic:
        beta = float(mvc[n])
        b = a = None
        for _ in range(20):
            hi = _backward(comp, s, mvc, beta)
            b0 = min(beta, float(hi[0]))
            b, a = _forward(comp, s, hi, b0)
            if abs(b[n] - b0) <= 1e-12 * max(1.0, b0):
                return MethodOutput(b, a, SolveStatus.OPTIMAL, None, "periodic fixed point reached")
            beta = float(b[n])
        return MethodOutput(b, a, SolveStatus.SOLVER_ERROR, None, "periodic iteration did not converge in 20 sweeps")
    b_start = problem.start_speed**2
    b_end = problem.end_speed**2
    hi = _backward(comp, s, mvc, b_end)
    if b_end > mvc[n] * (1.0 + 1e-12) + 1e-12:
        return MethodOutput.failed(n, SolveStatus.INFEASIBLE, "end speed above the maximum-velocity curve", n)
    if b_start > hi[0] * (1.0 + 1e-9) + 1e-12:
        idx, b, a = _brake_from(comp, s, mvc, b_start, b_end)
        return MethodOutput(b, a, SolveStatus.INFEASIBLE, idx,
                            f"start speed {problem.start_speed:g} m/s is not controllable: "
                            f"largest controllable {math.sqrt(max(hi[0], 0)):.6g} m/s")
    b, a = _forward(comp, s, hi, b_start)
    if b[n] < b_end * (1.0 - 1e-9) - 1e-12:
        return MethodOutput(b, a, SolveStatus.INFEASIBLE, n,
                            f"end speed {problem.end_speed:g} m/s cannot be reached: at most {math.sqrt(b[n]):.6g} m/s")
    b[n] = b_end if abs(b[n] - b_end) <= 1e-9 * max(1.0, b_end) else b[n]
    return MethodOutput(b, a, SolveStatus.OPTIMAL, None, "")
