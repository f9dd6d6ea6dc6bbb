"""Domains of attraction: one entry point, four methods, one `Region` result.

``estimate_region(system, method=...)`` with

* ``"analytic"``     -- the strip (3.11) of the SMC steering balance, ``|phi_g| <= pi/3``;
* ``"sampling"``     -- batch simulation of a grid or random set of initial states: the
  closed loop is RK4-discretized in CasADi, folded over the horizon and ``map``-ped over all
  samples; a sample converged when ``|x(T) - x_e|_inf <= tol``. Binomial (Wilson 95 %)
  confidence on the fraction;
* ``"sos"``          -- sum-of-squares inner estimate ``{V <= rho}`` for polynomial closed loops
  (cvxpy + Clarabel/SCS), alternating a rho-bisection with multiplier L (V fixed) and a
  V-search (L fixed, minimize the box integral of V), then an a-posteriori check: Gram
  eigenvalues and identity residual, with the sound test ``sum|r_a| <= lambda_min(Q)``;
* ``"reachability"`` -- the maximal region from which *some* admissible input balances the open
  loop: bisection along rays with a fixed-horizon minimum-energy OCP per trial (casadi Opti +
  Ipopt directly; the shared OCP layer ``ocp/ocp.py`` was being written concurrently).

Systems are `ClosedLoop` objects; `van_der_pol`, `smc_closed_loop` build the reference cases.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Literal

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError, ModelError, SolverError
from singletrack.models.core import Model

__all__ = ["ClosedLoop", "Region", "estimate_region", "van_der_pol", "smc_closed_loop", "van_der_pol_true_area",
           "METHODS"]

METHODS = ("analytic", "sampling", "sos", "reachability")
Poly = dict  # exponent tuple -> coefficient


@dataclass(frozen=True)
class ClosedLoop:
    """An autonomous system ``xdot = f(x)`` for DOA analysis.

    Attributes
    ----------
    name : str
    state_names : tuple of str
    f : casadi.Function
        ``f(x) -> xdot``, shapes (n,1) -> (n,1).
    box : (lower, upper)
        The analysis box, arrays of shape (n,).
    equilibrium : numpy.ndarray, shape (n,)
    polynomial : tuple of Poly, optional
        The exact polynomial right-hand side (exponent tuple -> coefficient) when it has one.
    open_loop : (Model, numpy.ndarray) or None
        Open-loop model and its parameters, for ``"reachability"``.
    info : dict
        Controller name and gains (``K``, ``lam`` for the strip (3.11)).
    """

    name: str
    state_names: tuple[str, ...]
    f: ca.Function
    box: tuple[np.ndarray, np.ndarray]
    equilibrium: np.ndarray
    polynomial: tuple[Poly, ...] | None = None
    open_loop: tuple[Model, np.ndarray] | None = None
    info: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.state_names)


@dataclass(frozen=True)
class Region:
    """Result of `estimate_region`.

    Attributes
    ----------
    method : str
    system : str
    contains : callable ``(X) -> bool array``
        Membership test for states ``X`` of shape (N, n) (or (n,)).
    boundary : numpy.ndarray, shape (M, n)
        Samples on (or next to) the region boundary.
    area : float
        Area/volume inside the analysis box (state units multiplied).
    certified : bool
        True only for an SOS region whose certificate check passed.
    statistics : dict
        Method-specific: sample counts and confidence, Gram eigenvalues, residuals, rho ...
    wall_time_s : float
    """

    method: str
    system: str
    contains: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    boundary: np.ndarray = field(repr=False)
    area: float
    certified: bool
    statistics: dict
    wall_time_s: float


# ============================================================================ systems
def van_der_pol(mu: float = 1.0) -> ClosedLoop:
    """Time-reversed Van der Pol: ``x1' = -x2, x2' = x1 + mu (x1^2 - 1) x2``; ROA = inside the limit cycle."""
    if not (math.isfinite(mu) and mu > 0):
        raise ConfigError(f"van_der_pol: mu = {mu!r}; accepted: finite > 0")
    x = ca.SX.sym("x", 2)
    f = ca.Function("vdp_rev", [x], [ca.vertcat(-x[1], x[0] + mu * (x[0] ** 2 - 1) * x[1])])
    poly = ({(0, 1): -1.0}, {(1, 0): 1.0, (2, 1): mu, (0, 1): -mu})
    return ClosedLoop("van-der-pol", ("x1", "x2"), f, (np.array([-3.0, -3.0]), np.array([3.0, 3.0])),
                      np.zeros(2), poly, None, {"controller": "none (reversed Van der Pol)", "mu": mu})


def van_der_pol_true_area(mu: float = 1.0, dt: float = 1e-3) -> float:
    """Area inside the Van der Pol limit cycle (forward system), by the shoelace formula over one period."""
    x = ca.SX.sym("x", 2)
    rhs = ca.vertcat(x[1], mu * (1 - x[0] ** 2) * x[1] - x[0])
    F = ca.integrator("vdp", "cvodes", {"x": x, "ode": rhs}, 0, 30.0, {"abstol": 1e-12, "reltol": 1e-12})
    x0 = np.array(F(x0=[2.0, 0.0])["xf"]).ravel()                     # converge onto the cycle
    grid = np.arange(1, int(20 / dt)) * dt
    G = ca.integrator("vdp_g", "cvodes", {"x": x, "ode": rhs}, 0, grid, {"abstol": 1e-12, "reltol": 1e-12})
    X = np.hstack([x0[:, None], np.array(G(x0=x0)["xf"])])
    # one period: first return to the half-line x2 = x0[1] crossing in the same direction
    s = X[1] - x0[1]
    cross = [i for i in np.where(np.sign(s[1:]) != np.sign(s[:-1]))[0] if i > 10]
    end = cross[1] + 1 if len(cross) > 1 else X.shape[1]
    P = X[:, :end]
    return float(0.5 * abs(np.dot(P[0], np.roll(P[1], -1)) - np.dot(P[1], np.roll(P[0], -1))))


def smc_closed_loop(K: float = 20.0, lam: float = 1.0, form: str = "simplified",
                    box: tuple[float, float] = (math.radians(10.0), 0.5)) -> ClosedLoop:
    """SMC steering balance (3.9) in closed loop with the stationary bicycle (3.8) or (3.5).

    ``box`` = (max |phi_b| in rad, max |dphi_b| in rad/s).
    """
    from singletrack.models.stationary_bicycle import stationary_bicycle
    from singletrack.mpc.balance import SMCOptions, SlidingModeSteering

    model = stationary_bicycle(form=form)  # type: ignore[arg-type]
    ctrl = SlidingModeSteering(model, SMCOptions(K=K, lam=lam))
    x = ca.SX.sym("x", 2)
    f = ca.Function("smc_cl", [x], [model.f(x, ctrl.law(x), model.p_default)])
    lo, hi = np.array([-box[0], -box[1]]), np.array([box[0], box[1]])
    return ClosedLoop(f"stationary-bicycle[{form}]", ("phi_b", "dphi_b"), f, (lo, hi), np.zeros(2), None,
                      (model, model.p_default), {"controller": "SlidingModeSteering (3.9)", "K": K, "lam": lam,
                                                 "form": form})


# ============================================================================ analytic
def _analytic(system: ClosedLoop, **kw) -> Region:
    if "K" not in system.info:
        raise ConfigError(f"estimate_region(method='analytic'): system {system.name!r} has no SMC gains; "
                          "accepted: a smc_closed_loop system")
    from singletrack.models.stationary_bicycle import stationary_bicycle

    _check_kw("analytic", kw, {"n_grid"})
    K, lam = system.info["K"], system.info["lam"]
    m = stationary_bicycle(form="simplified")

    def strip(X):
        X = np.atleast_2d(np.asarray(X, dtype=float))
        out = m.outputs(X, np.zeros((X.shape[0], 1)))
        f1, f2 = np.atleast_1d(out["f1"]), np.atleast_1d(out["f2"])
        num = -K / lam * X[:, 0] - (1 / lam + K) * X[:, 1] - f1                     # (3.11)
        return np.abs(num / f2) <= math.pi / 3

    n = int(kw.get("n_grid", 401))
    lo, hi = system.box
    area, _, _, bnd = _grid_area(strip, lo, hi, n)
    return Region("analytic", system.name, strip, bnd, area, False,
                  {"equation": "(3.11)", "grid": n}, 0.0)


def _grid_area(member, lo, hi, n):
    g = [np.linspace(lo[i], hi[i], n) for i in range(2)]
    X1, X2 = np.meshgrid(*g, indexing="ij")
    pts = np.column_stack([X1.ravel(), X2.ravel()])
    inside = member(pts).reshape(n, n)
    cell = (g[0][1] - g[0][0]) * (g[1][1] - g[1][0])
    edge = inside & ~(np.roll(inside, 1, 0) & np.roll(inside, -1, 0) & np.roll(inside, 1, 1) & np.roll(inside, -1, 1))
    return float(inside.sum() * cell), pts, inside, pts[edge.ravel()]


def _check_kw(method, kw, allowed):
    bad = set(kw) - set(allowed)
    if bad:
        raise ConfigError(f"estimate_region(method={method!r}): unknown options {sorted(bad)}; accepted: {sorted(allowed)}")


# ============================================================================ sampling
def simulate_batch(system: ClosedLoop, X0: np.ndarray, t_final: float, dt: float, escape: float = 1e3) -> np.ndarray:
    """Final states of many initial states, shape (N, n): RK4 folded over the horizon, mapped over samples.

    A trajectory leaving ``|x|_inf <= escape`` is frozen there (so divergence never overflows).
    """
    n = system.n
    x = ca.SX.sym("x", n)

    def f(z):
        return system.f(z)

    k1 = f(x)
    k2 = f(x + dt / 2 * k1)
    k3 = f(x + dt / 2 * k2)
    k4 = f(x + dt * k3)
    xn = ca.if_else(ca.norm_inf(x) > escape, x, x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    step = ca.Function("step", [x], [xn])
    steps = int(round(t_final / dt))
    horizon = step.fold(steps) if hasattr(step, "fold") else step.mapaccum(steps)
    X0 = np.atleast_2d(X0)
    out = horizon.map(X0.shape[0], "thread", 2)(X0.T)
    return np.array(out).T


def _sampling(system: ClosedLoop, **kw) -> Region:
    _check_kw("sampling", kw, {"n", "grid", "t_final", "dt", "tol", "seed"})
    n = int(kw.get("n", 10000))
    grid = bool(kw.get("grid", True))
    t_final, dt, tol = float(kw.get("t_final", 20.0)), float(kw.get("dt", 0.02)), float(kw.get("tol", 1e-3))
    if n < 4 or not (t_final > 0 and dt > 0 and tol > 0):
        raise ConfigError(f"sampling: n={n}, t_final={t_final}, dt={dt}, tol={tol}; accepted: n>=4 and positive others")
    lo, hi = system.box
    t0 = time.perf_counter()
    if grid:
        side = int(round(n ** (1 / system.n)))
        axes = [lo[i] + (np.arange(side) + 0.5) * (hi[i] - lo[i]) / side for i in range(system.n)]
        X0 = np.array(list(itertools.product(*axes)))
    else:
        rng = np.random.default_rng(int(kw.get("seed", 0)))
        X0 = lo + rng.random((n, system.n)) * (hi - lo)
    XT = simulate_batch(system, X0, t_final, dt)
    ok = np.all(np.isfinite(XT), axis=1) & (np.max(np.abs(XT - system.equilibrium), axis=1) <= tol)
    wall = time.perf_counter() - t0
    N = X0.shape[0]
    frac = ok.mean()
    z = 1.96
    centre = (frac + z**2 / (2 * N)) / (1 + z**2 / N)
    half = z * math.sqrt(frac * (1 - frac) / N + z**2 / (4 * N**2)) / (1 + z**2 / N)
    vol = float(np.prod(hi - lo))
    from scipy.spatial import cKDTree

    tree = cKDTree((X0 - lo) / (hi - lo))

    def member(X):
        X = np.atleast_2d(np.asarray(X, dtype=float))
        _, i = tree.query((X - lo) / (hi - lo))
        return ok[i] & np.all((X >= lo) & (X <= hi), axis=1)

    d, nb = tree.query((X0 - lo) / (hi - lo), k=min(5, N))
    bnd = X0[ok & ~np.all(ok[nb], axis=1)]
    stats = {"n_samples": N, "n_converged": int(ok.sum()), "fraction": float(frac),
             "fraction_ci95": [float(centre - half), float(centre + half)],
             "area_ci95": [float((centre - half) * vol), float((centre + half) * vol)],
             "grid": grid, "t_final": t_final, "dt": dt, "tol": tol,
             "samples_per_second": float(N / wall)}
    return Region("sampling", system.name, member, bnd, float(frac * vol), False, stats, wall)


# ============================================================================ polynomials
def _monomials(n, dmin, dmax):
    return [e for d in range(dmin, dmax + 1) for e in itertools.product(range(d + 1), repeat=n) if sum(e) == d]


def _padd(a: Poly, b: Poly, s=1.0) -> Poly:
    out = dict(a)
    for k, v in b.items():
        out[k] = out[k] + s * v if k in out else s * v
    return out


def _pmul(a: Poly, b: Poly) -> Poly:
    out: Poly = {}
    for (ka, va), (kb, vb) in itertools.product(a.items(), b.items()):
        k = tuple(i + j for i, j in zip(ka, kb))
        out[k] = out[k] + va * vb if k in out else va * vb
    return out


def _pdiff(a: Poly, i: int) -> Poly:
    out: Poly = {}
    for k, v in a.items():
        if k[i] > 0:
            kk = list(k)
            kk[i] -= 1
            out[tuple(kk)] = v * k[i]
    return out


def _peval(a: Poly, X: np.ndarray) -> np.ndarray:
    X = np.atleast_2d(X)
    return sum(float(v) * np.prod(X ** np.array(k), axis=1) for k, v in a.items())


def _lie(V: Poly, f: tuple[Poly, ...]) -> Poly:
    out: Poly = {}
    for i, fi in enumerate(f):
        out = _padd(out, _pmul(_pdiff(V, i), fi))
    return out


def _sos_constraint(cp, p: Poly, n: int, dmin: int, dmax: int):
    """Gram constraint ``p = z' Q z, Q >= 0`` with z the monomials of degree dmin..dmax."""
    z = _monomials(n, dmin, dmax)
    Q = cp.Variable((len(z), len(z)), PSD=True)
    pairs: dict = {}
    for i, j in itertools.product(range(len(z)), repeat=2):
        pairs.setdefault(tuple(a + b for a, b in zip(z[i], z[j])), []).append((i, j))
    cons = []
    for k in set(pairs) | set(p):
        lhs = sum(Q[i, j] for i, j in pairs.get(k, [])) if k in pairs else 0
        cons.append(lhs == p.get(k, 0))
    return Q, z, pairs, cons


def _numeric(p: Poly) -> Poly:
    return {k: float(v.value) if hasattr(v, "value") else float(v) for k, v in p.items()}


def _check_gram(p: Poly, Q: np.ndarray, z, pairs) -> dict:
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


def _gram_poly(Q, z) -> Poly:
    """``z' Q z`` as a Poly (Q numeric or a cvxpy matrix)."""
    out: Poly = {}
    for i, j in itertools.product(range(len(z)), repeat=2):
        k = tuple(a + b for a, b in zip(z[i], z[j]))
        out[k] = out[k] + Q[i, j] if k in out else Q[i, j]
    return out


def _neg(p: Poly) -> Poly:
    return {k: -v for k, v in p.items()}


def _solve(prob, solver: str) -> str:
    """Solve a cvxpy problem; a solver crash (Clarabel can panic on ill-conditioned cones) is a status."""
    try:
        prob.solve(solver=solver)
    except BaseException as exc:  # noqa: BLE001 - pyo3 PanicException derives from BaseException
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        return "error"
    return str(prob.status)


class _SOSProblem:
    """The ROA SOS conditions for ``xdot = f(x)`` (polynomial) and ``V`` of even degree.

    Decrease on the level set ``{V <= r}`` by the S-procedure:
    ``-Vdot - eps |x|^2 + L (V - r)`` SOS with ``L = z_L' Q_L z_L`` SOS (monomials of degree 1..l/2,
    so L(0) = 0 as the identity at x = 0 requires), and positivity ``V - eps |x|^2`` SOS.
    """

    def __init__(self, f, n, deg, ldeg, eps, solver):
        import cvxpy as cp

        self.cp, self.f, self.n, self.deg, self.eps, self.solver = cp, f, n, deg, eps, solver
        self.backoff = 0.9
        self.zL = _monomials(n, 1, ldeg // 2)
        fdeg = max(sum(k) for fi in f for k in fi)
        self.half = (max(deg + fdeg - 1, ldeg + deg) + 1) // 2
        self.xx: Poly = {tuple(2 * int(a == i) for a in range(n)): 1.0 for i in range(n)}

    def decrease(self, V: Poly, L: Poly, r: float) -> Poly:
        return _padd(_padd(_neg(_lie(V, self.f)), self.xx, -self.eps), _pmul(L, _padd(V, {(0,) * self.n: r}, -1.0)))

    def multiplier(self, V: Poly, r: float, margin: bool = False):
        """Q_L (numeric) making the decrease condition SOS at level r, or None. ``margin``: max Gram margin."""
        cp = self.cp
        QL = cp.Variable((len(self.zL), len(self.zL)), PSD=True)
        Q, z, pairs, cons = _sos_constraint(cp, self.decrease(V, _gram_poly(QL, self.zL), r), self.n, 1, self.half)
        if margin:
            t = cp.Variable()
            prob = cp.Problem(cp.Maximize(t), cons + [Q >> t * np.eye(len(z)), t <= 1e-3])
        else:
            prob = cp.Problem(cp.Minimize(0), cons)
        if _solve(prob, self.solver) != "optimal":
            return None
        if prob.status != "optimal" or (margin and (prob.value is None or prob.value < -1e-9)):
            return None
        return QL.value.copy()

    def rho_step(self, V: Poly, hi_r: float, steps: int = 16):
        """Largest certified level by bisection on [0, hi_r]: (rho, Q_L at the backed-off level 0.9 rho)."""
        lo_r, best = 0.0, None
        for _ in range(steps):
            r = 0.5 * (lo_r + hi_r)
            if self.multiplier(V, r) is not None:
                lo_r, best = r, r
            else:
                hi_r = r
        if best is None:
            return None
        QL = self.multiplier(V, self.backoff * best, margin=True)
        return (best, QL) if QL is not None else None

    def v_step(self, QL, points: np.ndarray):
        """New V (level 1) with L fixed: minimize the mean of V over ``points`` (pushes {V <= 1} out)."""
        cp = self.cp
        mons = _monomials(self.n, 2, self.deg)
        c = cp.Variable(len(mons))
        Vp: Poly = {m: c[i] for i, m in enumerate(mons)}
        _, _, _, c1 = _sos_constraint(cp, _padd(Vp, self.xx, -self.eps), self.n, 1, self.deg // 2)
        _, _, _, c2 = _sos_constraint(cp, self.decrease(Vp, _gram_poly(QL, self.zL), 1.0), self.n, 1, self.half)
        Mon = np.array([np.prod(points ** np.array(m), axis=1) for m in mons]).T
        prob = cp.Problem(cp.Minimize(cp.sum(Mon @ c) / len(points)), c1 + c2)
        if _solve(prob, self.solver) != "optimal":
            return None
        if prob.status != "optimal":
            return None
        return {m: float(c.value[i]) for i, m in enumerate(mons)}

    def certificate(self, V: Poly, r: float) -> dict:
        """A-posteriori check at level r: Gram matrices with maximal margin, their eigenvalues and residuals."""
        cp = self.cp
        out = {}
        QL = self.multiplier(V, r, margin=True)
        if QL is None:
            return {"decrease": {"passed": False, "reason": "no multiplier with a positive Gram margin"},
                    "positivity": {"passed": False}}
        QL = 0.5 * (QL + QL.T)
        lamL = float(np.linalg.eigvalsh(QL).min()) if QL.size else 0.0
        for name, e, dmax in (("positivity", _padd(V, self.xx, -self.eps), self.deg // 2),
                              ("decrease", self.decrease(V, _gram_poly(QL, self.zL), r), self.half)):
            Q, z, pairs, cons = _sos_constraint(cp, e, self.n, 1, dmax)
            t = cp.Variable()
            prob = cp.Problem(cp.Maximize(t), cons + [Q >> t * np.eye(len(z)), t <= 1.0])
            _solve(prob, self.solver)
            out[name] = _check_gram(e, Q.value, z, pairs) if Q.value is not None else {"passed": False}
        # the multiplier must be PSD too (it is used as given: rounding of Q_L only moves the identity,
        # which the decrease residual above already measures)
        out["multiplier"] = {"lambda_min": lamL, "passed": bool(lamL >= -1e-12)}
        return out


def _sos(system: ClosedLoop, **kw) -> Region:
    if system.polynomial is None:
        raise ModelError(
            f"estimate_region(method='sos'): system {system.name!r} is not polynomial (no `polynomial` "
            "right-hand side); accepted: a ClosedLoop with an exact polynomial f, e.g. after recasting or a "
            "Taylor model with a stated remainder")
    _check_kw("sos", kw, {"degree", "multiplier_degree", "iterations", "solver", "eps", "n_area", "grow", "backoff"})
    deg = int(kw.get("degree", 4))
    if deg < 2 or deg % 2:
        raise ConfigError(f"sos: degree = {deg}; accepted: even >= 2")
    ldeg = int(kw.get("multiplier_degree", deg))
    if ldeg < 2 or ldeg % 2:
        raise ConfigError(f"sos: multiplier_degree = {ldeg}; accepted: even >= 2")
    iters = int(kw.get("iterations", 12 if deg > 2 else 0))
    solver = kw.get("solver", "CLARABEL")
    eps = float(kw.get("eps", 1e-4))
    grow = float(kw.get("grow", 3.0))
    n, f = system.n, system.polynomial
    t0 = time.perf_counter()
    A = np.zeros((n, n))
    for i, fi in enumerate(f):
        for k, v in fi.items():
            if sum(k) == 1:
                A[i, k.index(1)] = v
    from scipy.linalg import solve_continuous_lyapunov

    if np.max(np.linalg.eigvals(A).real) >= 0:
        raise ModelError(f"sos: the linearization of {system.name!r} at the origin is not Hurwitz; "
                         "no quadratic start for the V search")
    unit = [tuple(int(a == i) for a in range(n)) for i in range(n)]          # x_1 .. x_n in variable order
    V = _gram_poly(solve_continuous_lyapunov(A.T, -np.eye(n)), unit)          # linearization's quadratic
    sp = _SOSProblem(f, n, deg, ldeg, eps, solver)
    sp.backoff = float(kw.get("backoff", 0.9))
    lo, hi = system.box
    best = sp.rho_step(V, 10.0 * max(1.0, max(abs(v) for v in V.values())))
    if best is None:
        raise SolverError("sos: no feasible level set for the linearization's quadratic V")
    history = [best[0]]
    G = np.array(list(itertools.product(*[np.linspace(lo[a], hi[a], 41) for a in range(n)])))
    for _ in range(iters):
        rho, QL = best
        level = sp.backoff * rho
        S = G[_peval(V, G) <= grow * level]
        Vn = sp.v_step(QL * 1.0, S) if len(S) else None
        if Vn is None:
            break
        # V-step's V is normalized to level 1 for the multiplier of level backoff*rho; rho_step re-levels it
        nb = sp.rho_step(Vn, 4.0)
        if nb is None:
            break
        V, best = Vn, nb
        history.append(best[0])
    # certify at the largest of a few backed-off levels whose check passes
    for frac in (0.99, 0.97, 0.95, 0.9, 0.8):
        rho_c = frac * best[0]
        checks = sp.certificate(V, rho_c)
        certified = all(c.get("passed", False) for c in checks.values())
        if certified:
            break
    wall = time.perf_counter() - t0

    def member(X):
        X = np.atleast_2d(np.asarray(X, dtype=float))
        return _peval(V, X) <= rho_c

    n_area = int(kw.get("n_area", 401))
    area, _, _, bnd = _grid_area(member, lo, hi, n_area) if n == 2 else (float("nan"), None, None, np.zeros((0, n)))
    stats = {"degree": deg, "multiplier_degree": ldeg, "rho": rho_c, "rho_history": [float(h) for h in history],
             "V": {str(k): v for k, v in V.items()}, "checks": checks, "solver": solver, "eps": eps}
    return Region("sos", system.name, member, bnd, area, certified, stats, wall)


# ============================================================================ reachability
def _reachability(system: ClosedLoop, **kw) -> Region:
    if system.open_loop is None:
        raise ConfigError(f"estimate_region(method='reachability'): system {system.name!r} has no open-loop "
                          "model with inputs; accepted: a ClosedLoop with open_loop=(Model, p)")
    _check_kw("reachability", kw, {"n_rays", "horizon", "intervals", "tol", "bisections"})
    model, p = system.open_loop
    n_rays = int(kw.get("n_rays", 48))
    T, N = float(kw.get("horizon", 8.0)), int(kw.get("intervals", 40))
    tol, nb = float(kw.get("tol", 1e-4)), int(kw.get("bisections", 10))
    lo, hi = system.box
    F = model.discretize(T / N, __import__("singletrack.models.core", fromlist=["IntegratorOptions"])
                         .IntegratorOptions(substeps=4))
    ulo, uhi = model.u.lower, model.u.upper
    opti = ca.Opti()
    X = opti.variable(model.nx, N + 1)
    U = opti.variable(model.nu, N)
    x0 = opti.parameter(model.nx)
    opti.subject_to(X[:, 0] == x0)
    for k in range(N):
        opti.subject_to(X[:, k + 1] == F(X[:, k], U[:, k], p))
        opti.subject_to(opti.bounded(ulo, U[:, k], uhi))
    opti.subject_to(X[:, N] == 0)
    opti.minimize(ca.sumsqr(U))                                     # minimum energy
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "max_iter": 200, "tol": 1e-8})

    def feasible(x):
        opti.set_value(x0, x)
        opti.set_initial(X, np.linspace(x, np.zeros_like(x), N + 1).T)
        opti.set_initial(U, 0)
        try:
            opti.solve()
            return True
        except RuntimeError:
            return False

    t0 = time.perf_counter()
    scale = hi
    radii, pts = [], []
    for th in np.linspace(0, 2 * np.pi, n_rays, endpoint=False):
        d = np.array([math.cos(th), math.sin(th)]) * scale
        rmax = 1.0 / np.max(np.abs(d) / hi)
        a, b = 0.0, rmax
        if feasible(b * d):
            a = b
        else:
            for _ in range(nb):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if feasible(mid * d) else (a, mid)
        radii.append(a)
        pts.append(a * d)
    wall = time.perf_counter() - t0
    pts = np.array(pts)
    area = float(0.5 * abs(np.dot(pts[:, 0], np.roll(pts[:, 1], -1)) - np.dot(pts[:, 1], np.roll(pts[:, 0], -1))))
    from matplotlib.path import Path

    poly = Path(pts)

    def member(Xq):
        Xq = np.atleast_2d(np.asarray(Xq, dtype=float))
        return poly.contains_points(Xq)

    stats = {"n_rays": n_rays, "horizon": T, "intervals": N, "bisections": nb,
             "note": "star-shaped polygon through the ray bisection points; per-ray fixed-horizon "
                     "min-energy OCP (casadi Opti + Ipopt) with |u| at the model bounds and x(T) = 0"}
    return Region("reachability", system.name, member, pts, area, False, stats, wall)


def estimate_region(system: ClosedLoop, method: Literal["analytic", "sampling", "sos", "reachability"] = "sampling",
                    **options: Any) -> Region:
    """Estimate the domain of attraction of ``system`` by ``method``.

    Parameters
    ----------
    system : ClosedLoop
    method : {"analytic", "sampling", "sos", "reachability"}
    **options
        analytic: ``n_grid``; sampling: ``n``, ``grid``, ``t_final`` (s), ``dt`` (s), ``tol``, ``seed``;
        sos: ``degree`` (even), ``iterations``, ``solver``, ``eps``, ``n_area``;
        reachability: ``n_rays``, ``horizon`` (s), ``intervals``, ``tol``, ``bisections``.
        Unknown options raise `ConfigError`.

    Returns
    -------
    Region
    """
    if not isinstance(system, ClosedLoop):
        raise ConfigError(f"estimate_region: system of type {type(system).__name__}; accepted: ClosedLoop")
    table = {"analytic": _analytic, "sampling": _sampling, "sos": _sos, "reachability": _reachability}
    if method not in table:
        raise ConfigError(f"estimate_region: method = {method!r}; accepted: {list(METHODS)}")
    return table[method](system, **options)
