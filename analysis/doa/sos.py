"""The SOS region: a sum-of-squares inner estimate ``{V <= rho}`` of the domain of attraction.

For polynomial closed loops, or polytopic polynomial models (`PolynomialModel`: a recast or a
Taylor model with a bounded remainder, valid on a semialgebraic domain), with cvxpy and
Clarabel/SCS: a rho-bisection with the multipliers L (V fixed) alternates with a V-search (L
fixed, minimize the box integral of V); then an a-posteriori check of the Gram matrices
(eigenvalues and identity residual) with the sound test ``sum|r_a| <= lambda_min(Q)``.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from singletrack._optional import require
from singletrack.analysis.doa.polynomial import Poly, PolynomialModel, gram_poly, lie, monomials, neg, padd, peval, pmul
from singletrack.analysis.doa.region import Region, check_options, grid_area
from singletrack.analysis.doa.systems import ClosedLoop
from singletrack.errors import ConfigError, ModelError, SolverError
from singletrack.status import SolveStatus

__all__ = ["sos_region", "sos_constraint", "check_gram"]


def sos_constraint(cp, p: Poly, n: int, dmin: int, dmax: int, clip: bool = False):
    """Gram constraint ``p = z' Q z, Q >= 0`` with z the monomials of degree dmin..dmax.

    ``clip``: dmax is clipped to half the degree of ``p`` (its terms that are not a numeric 0). A
    Gram row of a higher monomial has a zero diagonal: the feasible set is the same, but no Q is
    strictly positive definite, so no Gram margin exists. Unclipped is kept for exact polynomial
    systems (it is what the Van der Pol reference results were computed with).
    """
    live = [sum(k) for k, v in p.items() if not (isinstance(v, (int, float, np.floating)) and v == 0)]
    if clip and live:
        dmax = max(dmin, min(dmax, (max(live) + 1) // 2))
    z = monomials(n, dmin, dmax)
    Q = cp.Variable((len(z), len(z)), PSD=True)
    pairs: dict = {}
    for i, j in itertools.product(range(len(z)), repeat=2):
        pairs.setdefault(tuple(a + b for a, b in zip(z[i], z[j])), []).append((i, j))
    cons = []
    for k in set(pairs) | set(p):
        lhs = sum(Q[i, j] for i, j in pairs.get(k, [])) if k in pairs else 0
        cons.append(lhs == p.get(k, 0))
    return Q, z, pairs, cons


def check_gram(p: Poly, Q: np.ndarray, z, pairs) -> dict:
    """A-posteriori check of ``p = z' Q z, Q >= 0`` for a numeric Q.

    Q is first projected (least squares) onto the affine set of Gram matrices that satisfy the
    coefficient identity, symmetric; then with ``r`` the remaining coefficient residual, ``p >= 0``
    everywhere is proven when ``sum |r_a| <= lambda_min(Q)``: every monomial ``x^a`` of p is some
    ``z_i z_j``, so ``|r(x)| <= sum |r_a| z'z <= z' Q z``.
    """
    Q = 0.5 * (Q + Q.T)
    m = len(z)
    keys = sorted(set(pairs) | set(p))
    iu = [(i, j) for i in range(m) for j in range(i, m)]
    col = {ij: c for c, ij in enumerate(iu)}
    Amat = np.zeros((len(keys), len(iu)))
    for r_, k in enumerate(keys):
        for i, j in pairs.get(k, []):
            Amat[r_, col[(min(i, j), max(i, j))]] += 1.0
    q = np.array([Q[i, j] for i, j in iu])
    bvec = np.array([float(p.get(k, 0.0)) for k in keys])
    q = q + np.linalg.lstsq(Amat, bvec - Amat @ q, rcond=None)[0]
    Qp = np.zeros((m, m))
    for (i, j), v in zip(iu, q):
        Qp[i, j] = Qp[j, i] = v
    resid = bvec - Amat @ q
    lam_min = float(np.linalg.eigvalsh(Qp).min())
    r1 = float(np.abs(resid).sum())
    return {"lambda_min": lam_min, "residual_l1": r1, "residual_max": float(np.abs(resid).max()),
            "size": m, "passed": bool(lam_min > 0 and r1 <= lam_min)}


def _solve_cvx(prob, solver: str) -> str:
    """Solve a cvxpy problem; a solver crash (Clarabel can panic on ill-conditioned cones) is a status."""
    try:
        prob.solve(solver=solver)
    except BaseException as exc:  # noqa: BLE001 - pyo3 PanicException derives from BaseException
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        return "error"
    return str(prob.status)


class _SOSProblem:
    """The ROA SOS conditions for a polytopic polynomial model and ``V`` of even degree.

    For every vertex field ``f_k`` the decrease on ``{V <= r}`` by the S-procedure:
    ``-grad V . f_k - eps |x|^2 + L_k (V - r)`` SOS with ``L_k = z_L' Q_L z_L`` SOS (monomials of
    degree 1..l/2, so L_k(0) = 0 as the identity at x = 0 requires). For every domain polynomial
    ``g_j`` the containment ``{V <= r} in {g_j >= 0}``: ``g_j - s_j (r - V)`` SOS, ``s_j >= 0``
    a constant. Positivity: ``V - eps |x|^2`` SOS. Since ``f(x)`` lies in the convex hull of the
    ``f_k(x)`` on the domain and ``grad V . f`` is affine in ``f``, these prove
    ``dV/dt <= -eps |x|^2`` on ``{V <= r}``, hence invariance and convergence.
    """

    def __init__(self, fs, domain, n, deg, ldeg, eps, solver):
        cp = require("cvxpy", "the SOS region-of-attraction certificate")

        self.cp, self.fs, self.domain, self.n, self.deg, self.eps, self.solver = (
            cp, tuple(fs), tuple(domain), n, deg, eps, solver)
        self.f = self.fs[0]
        self.backoff = 0.9
        self.zL = monomials(n, 1, ldeg // 2)
        fdeg = max(sum(k) for f in self.fs for fi in f for k in fi)
        self.half = (max(deg + fdeg - 1, ldeg + deg) + 1) // 2
        gdeg = max([sum(k) for g in self.domain for k in g] + [0])
        self.ghalf = (max(deg, gdeg) + 1) // 2
        self.xx: Poly = {tuple(2 * int(a == i) for a in range(n)): 1.0 for i in range(n)}
        self.clip = bool(self.domain)     # Gram bases clipped to the degree (see sos_constraint)

    def decrease(self, V: Poly, L: Poly, r: float, f=None) -> Poly:
        f = self.f if f is None else f
        return padd(padd(neg(lie(V, f)), self.xx, -self.eps), pmul(L, padd(V, {(0,) * self.n: r}, -1.0)))

    def containment(self, V: Poly, s, r: float, g: Poly) -> Poly:
        """``g - s (r - V)`` (s a scalar, numeric or cvxpy)."""
        return padd(g, pmul({(0,) * self.n: s}, padd({(0,) * self.n: r}, V, -1.0)), -1.0)

    def _conditions(self, V: Poly, mult, r: float):
        """(name, polynomial, dmin, dmax) of the level-r conditions for multipliers ``mult = (QLs, ss)``."""
        QLs, ss = mult
        out = [(f"decrease[{k}]", self.decrease(V, gram_poly(QL, self.zL), r, f), 1, self.half)
               for k, (QL, f) in enumerate(zip(QLs, self.fs))]
        out += [(f"domain[{j}]", self.containment(V, s, r, g), 0, self.ghalf)
                for j, (s, g) in enumerate(zip(ss, self.domain))]
        return out

    def multiplier(self, V: Poly, r: float, margin: bool = False):
        """Multipliers ``(Q_L per vertex, s per domain polynomial)`` (numeric) at level r, or None.

        ``margin``: maximize a common lower bound on the Gram eigenvalues (capped at 1e-3).
        """
        cp = self.cp
        QLs = [cp.Variable((len(self.zL), len(self.zL)), PSD=True) for _ in self.fs]
        ss = [cp.Variable(nonneg=True) for _ in self.domain]
        cons, grams = [], []
        for _, e, dmin, dmax in self._conditions(V, (QLs, ss), r):
            Q, z, _, c = sos_constraint(cp, e, self.n, dmin, dmax, self.clip)
            cons += c
            grams.append((Q, len(z)))
        if margin:
            t = cp.Variable()
            prob = cp.Problem(cp.Maximize(t), cons + [Q >> t * np.eye(m) for Q, m in grams] + [t <= 1e-3])
        else:
            prob = cp.Problem(cp.Minimize(0), cons)
        if _solve_cvx(prob, self.solver) != "optimal":
            return None
        if prob.status != "optimal" or (margin and (prob.value is None or prob.value < -1e-9)):
            return None
        return [QL.value.copy() for QL in QLs], [max(float(s.value), 0.0) for s in ss]

    def _bisect(self, V: Poly, lo_r: float, hi_r: float, best, steps: int):
        """Bisect the level on [lo_r, hi_r] ``steps`` times; the largest feasible level found, or ``best``."""
        for _ in range(steps):
            r = 0.5 * (lo_r + hi_r)
            if self.multiplier(V, r) is not None:
                lo_r, best = r, r
            else:
                hi_r = r
        return best

    def rho_step(self, V: Poly, hi_r: float, steps: int = 16):
        """Largest certified level by bisection on [0, hi_r]: (rho, multipliers at the backed-off level)."""
        top, lo_r = hi_r, 0.0
        best = self._bisect(V, lo_r, hi_r, None, steps)
        if best is None:
            # the level may lie below the bisection's resolution top / 2^steps (thin domains): search
            # geometrically down to 1e-12 top, then bisect the decade that brackets it
            hi_r = top / 2**steps
            while best is None and hi_r > 1e-12 * top:
                r = hi_r / 10
                if self.multiplier(V, r) is not None:
                    lo_r, best = r, r
                else:
                    hi_r = r
            if best is None:
                return None
            best = self._bisect(V, lo_r, hi_r, best, steps)
        mult = self.multiplier(V, self.backoff * best, margin=True)
        return (best, mult) if mult is not None else None

    def v_step(self, mult, points: np.ndarray, level: float = 1.0):
        """New V (level 1) with the multipliers fixed: minimize the mean of V over ``points``.

        ``mult`` are the multipliers found at ``level`` for the current V; ``V / level`` has level 1
        with the same ``L_k`` (and a weaker eps term) and the domain multipliers ``s_j * level``.
        """
        cp = self.cp
        mult = (mult[0], [s * level for s in mult[1]])
        mons = monomials(self.n, 2, self.deg)
        c = cp.Variable(len(mons))
        Vp: Poly = {m: c[i] for i, m in enumerate(mons)}
        _, _, _, cons = sos_constraint(cp, padd(Vp, self.xx, -self.eps), self.n, 1, self.deg // 2, self.clip)
        for _, e, dmin, dmax in self._conditions(Vp, mult, 1.0):
            cons += sos_constraint(cp, e, self.n, dmin, dmax, self.clip)[3]
        Mon = np.array([np.prod(points ** np.array(m), axis=1) for m in mons]).T
        prob = cp.Problem(cp.Minimize(cp.sum(Mon @ c) / len(points)), cons)
        if _solve_cvx(prob, self.solver) != "optimal":
            return None
        if prob.status != "optimal":
            return None
        return {m: float(c.value[i]) for i, m in enumerate(mons)}

    def certificate(self, V: Poly, r: float) -> dict:
        """A-posteriori check at level r: Gram matrices with maximal margin, their eigenvalues and residuals."""
        cp = self.cp
        out = {}
        mult = self.multiplier(V, r, margin=True)
        if mult is None:
            return {"decrease": {"passed": False, "reason": "no multiplier with a positive Gram margin"},
                    "positivity": {"passed": False}}
        QLs, ss = mult
        QLs = [0.5 * (QL + QL.T) for QL in QLs]
        conds = [("positivity", padd(V, self.xx, -self.eps), 1, self.deg // 2)]
        conds += self._conditions(V, (QLs, ss), r)
        for name, e, dmin, dmax in conds:
            if len(self.fs) == 1 and name == "decrease[0]":
                name = "decrease"                                   # the single-field key of earlier versions
            Q, z, pairs, cons = sos_constraint(cp, e, self.n, dmin, dmax, self.clip)
            t = cp.Variable()
            prob = cp.Problem(cp.Maximize(t), cons + [Q >> t * np.eye(len(z)), t <= 1.0])
            _solve_cvx(prob, self.solver)
            out[name] = check_gram(e, Q.value, z, pairs) if Q.value is not None else {"passed": False}
        # the multipliers are used as given (rounding of Q_L or s only moves the identity, which the
        # residuals above measure); they must be PSD / nonnegative themselves
        lamL = min([float(np.linalg.eigvalsh(QL).min()) if QL.size else 0.0 for QL in QLs])
        out["multiplier"] = {"lambda_min": lamL, "passed": bool(lamL >= -1e-12)}
        if ss:
            out["domain_multipliers"] = {"s": [float(s) for s in ss], "passed": bool(min(ss) >= 0)}
        return out


def _polynomial_model(system: ClosedLoop) -> PolynomialModel:
    """The system's `PolynomialModel`, or its exact polynomial right-hand side as a one-vertex model."""
    if system.polynomial_model is not None:
        return system.polynomial_model
    if system.polynomial is not None:
        return PolynomialModel((tuple(system.polynomial),), (), np.ones(system.n),
                               "exact polynomial right-hand side; no remainder")
    raise ModelError(
        f"estimate_region(method='sos'): system {system.name!r} is not polynomial (no `polynomial` "
        "right-hand side and no `polynomial_model`); accepted: a ClosedLoop with an exact polynomial f, or "
        "a PolynomialModel (recast or Taylor model with a stated, bounded remainder), e.g. "
        "smc_closed_loop(..., polynomialize=True)")


def _even_degree(name: str, value) -> int:
    d = int(value)
    if d < 2 or d % 2:
        raise ConfigError(f"sos: {name} = {d}; accepted: even >= 2")
    return d


def sos_region(system: ClosedLoop, **kw) -> Region:
    """The certified inner estimate ``{V <= rho}`` (inside the model's domain) of a polynomial closed loop.

    Starting from the linearization's quadratic Lyapunov function (or, on a domain at degree > 2,
    from the searched quadratic), ``iterations`` rounds of rho-bisection and V-search grow the
    level set; the result is certified at the largest of a few backed-off levels whose
    a-posteriori check passes.

    Parameters
    ----------
    system : ClosedLoop
        With an exact ``polynomial`` right-hand side or a ``polynomial_model``.
    degree : int, optional
        Even degree of V (default 4).
    multiplier_degree : int, optional
        Even degree of the S-procedure multipliers L (default: ``degree``).
    iterations : int, optional
        V-search rounds (default 12 for degree > 2, else 0).
    solver : str, optional
        cvxpy solver name (default ``"CLARABEL"``).
    eps : float, optional
        Margin of ``V >= eps |x|^2`` and ``dV/dt <= -eps |x|^2`` (scaled coordinates; default 1e-4).
    n_area : int, optional
        Grid points per axis for the area of a planar region (default 401).
    grow, backoff : float, optional
        The V-step pushes out the grid points inside ``grow * backoff * rho`` (default 3, 0.9).
    v_grid : int, optional
        Grid points per axis of those V-step points (default 41).

    Returns
    -------
    Region
        ``certified`` and status ``SOLVED`` when every check passed, else ``ACCEPTABLE``.

    Raises
    ------
    ModelError
        The system is not polynomial, or its linearization is not Hurwitz.
    SolverError
        No level set of the start V is feasible.
    """
    pm = _polynomial_model(system)
    check_options("sos", kw, {"degree", "multiplier_degree", "iterations", "solver", "eps", "n_area", "grow",
                              "backoff", "v_grid"})
    deg = _even_degree("degree", kw.get("degree", 4))
    ldeg = _even_degree("multiplier_degree", kw.get("multiplier_degree", deg))
    iters = int(kw.get("iterations", 12 if deg > 2 else 0))
    solver = kw.get("solver", "CLARABEL")
    eps = float(kw.get("eps", 1e-4))
    grow = float(kw.get("grow", 3.0))
    n = system.n
    scale = np.asarray(pm.scale, dtype=float)
    t0 = time.perf_counter()
    A = np.zeros((n, n))
    for f in pm.vertices:
        for i, fi in enumerate(f):
            for k, v in fi.items():
                if sum(k) == 1:
                    A[i, k.index(1)] += v / len(pm.vertices)
    from scipy.linalg import solve_continuous_lyapunov

    if np.max(np.linalg.eigvals(A).real) >= 0:
        raise ModelError(f"sos: the linearization of {system.name!r} at the origin is not Hurwitz; "
                         "no quadratic start for the V search")
    unit = [tuple(int(a == i) for a in range(n)) for i in range(n)]          # x_1 .. x_n in variable order
    V = gram_poly(solve_continuous_lyapunov(A.T, -np.eye(n)), unit)          # linearization's quadratic
    lo, hi = system.box
    n_v = int(kw.get("v_grid", 41))       # grid per axis whose points inside grow*level the V-step pushes out
    G = np.array(list(itertools.product(*[np.linspace(lo[a], hi[a], n_v) for a in range(n)]))) / scale
    backoff = float(kw.get("backoff", 0.9))

    def search(V, d, ld):
        sp = _SOSProblem(pm.vertices, pm.domain, n, d, ld, eps, solver)
        sp.backoff = backoff
        best = sp.rho_step(V, 10.0 * max(1.0, max(abs(v) for v in V.values())))
        if best is None:
            return sp, V, None, []
        history = [best[0]]
        for _ in range(iters):
            rho, mult = best
            level = sp.backoff * rho
            S = G[peval(V, G) <= grow * level]
            Vn = sp.v_step(mult, S, level) if len(S) else None
            if Vn is None:
                break
            # V-step's V is normalized to level 1 for the multipliers of level backoff*rho; rho_step re-levels it
            nb = sp.rho_step(Vn, 4.0)
            if nb is None:
                break
            V, best = Vn, nb
            history.append(best[0])
        return sp, V, best, history

    start = "linearization's quadratic"
    # on a domain the linearization's V can get stuck at a tiny level at degree > 2 (measured on the
    # exact-model bicycle: 5 % of the degree-2 area); there the searched quadratic is the start
    best = None
    if not (pm.domain and deg > 2):
        sp, V, best, history = search(V, deg, ldeg)
    if best is None and deg > 2:
        # thin domains: the linearization's V may have no level the higher-degree programs solve
        # accurately; start instead from the searched quadratic V, normalized to level 1
        _, V2, b2, h2 = search(V, 2, 2)
        if b2 is not None:
            V2 = {k: v / b2[0] for k, v in V2.items()}
            sp, V, best, history = search(V2, deg, ldeg)
            history, start = h2 + history, f"searched quadratic (degree 2, then degree {deg})"
    if best is None:
        raise SolverError(f"sos: no feasible level set for the {start} V")
    # certify at the largest of a few backed-off levels whose check passes
    for frac in (0.99, 0.97, 0.95, 0.9, 0.8):
        rho_c = frac * best[0]
        checks = sp.certificate(V, rho_c)
        certified = all(c.get("passed", False) for c in checks.values())
        if certified:
            break
    wall = time.perf_counter() - t0

    def member(X):
        X = np.atleast_2d(np.asarray(X, dtype=float)) / scale
        ok = peval(V, X) <= rho_c
        # the model (and so the certificate) only speaks for its domain; the level set is inside it
        for g in pm.domain:
            ok &= peval(g, X) >= 0
        return ok

    n_area = int(kw.get("n_area", 401))
    area, _, _, bnd = grid_area(member, lo, hi, n_area) if n == 2 else (float("nan"), None, None, np.zeros((0, n)))
    stats = {"degree": deg, "multiplier_degree": ldeg, "rho": rho_c, "rho_history": [float(h) for h in history],
             "V": {str(k): v for k, v in V.items()}, "checks": checks, "solver": solver, "eps": eps,
             "coordinates": "x / scale" if np.any(scale != 1) else "x", "scale": scale.tolist(),
             "n_vertices": len(pm.vertices), "n_domain": len(pm.domain), "remainder": pm.remainder,
             "start": start}
    if certified:
        status, message = SolveStatus.SOLVED, f"certified {{V <= {rho_c:.6g}}} (degree {deg}, start: {start})"
    else:
        status, message = SolveStatus.ACCEPTABLE, (
            f"{{V <= {rho_c:.6g}}} is not certified: the a-posteriori check failed at every backed-off level")
    return Region("sos", system.name, member, bnd, area, certified, stats, status=status, message=message,
                  solve_time_s=wall)

