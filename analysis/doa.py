"""Domains of attraction: one entry point, four methods, one `Region` result.

``estimate_region(system, method=...)`` with

* ``"analytic"``     -- the strip (3.11) of the SMC steering balance, ``|phi_g| <= pi/3``;
* ``"sampling"``     -- batch simulation of a grid or random set of initial states: the
  closed loop is RK4-discretized in CasADi, folded over the horizon and ``map``-ped over all
  samples; a sample converged when ``|x(T) - x_e|_inf <= tol``. Binomial (Wilson 95 %)
  confidence on the fraction;
* ``"sos"``          -- sum-of-squares inner estimate ``{V <= rho}`` for polynomial closed loops, or
  polytopic polynomial models (`PolynomialModel`: recast or Taylor model with a bounded remainder,
  valid on a semialgebraic domain) (cvxpy + Clarabel/SCS), alternating a rho-bisection with multiplier L (V fixed) and a
  V-search (L fixed, minimize the box integral of V), then an a-posteriori check: Gram
  eigenvalues and identity residual, with the sound test ``sum|r_a| <= lambda_min(Q)``;
* ``"reachability"`` -- the maximal region from which *some* admissible input balances the open
  loop within a horizon: by default one maximum-radius OCP per ray on the shared OCP layer
  (`singletrack.ocp.OCP`); ``approach="bisection"`` bisects each ray with a fixed-horizon
  minimum-energy feasibility problem (casadi Opti + Ipopt) as an independent cross-check.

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

__all__ = ["ClosedLoop", "PolynomialModel", "Region", "estimate_region", "van_der_pol", "smc_closed_loop",
           "smc_polynomial_model", "gyro_closed_loop", "rider_closed_loop", "van_der_pol_true_area",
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
    polynomial_model : PolynomialModel, optional
        A polytopic polynomial model on a domain (recast / Taylor model), for ``"sos"``.
    distance : casadi.Function, optional
        ``d(x) >= 0``, (n,1) -> scalar: distance to the attractor used by ``"sampling"``
        (converged when ``d(x(T)) <= tol``); default ``|x - equilibrium|_inf``. An orbit
        (the gyro balancer's) needs its own.
    """

    name: str
    state_names: tuple[str, ...]
    f: ca.Function
    box: tuple[np.ndarray, np.ndarray]
    equilibrium: np.ndarray
    polynomial: tuple[Poly, ...] | None = None
    open_loop: tuple[Model, np.ndarray] | None = None
    info: dict = field(default_factory=dict)
    polynomial_model: "PolynomialModel | None" = None
    distance: ca.Function | None = None

    @property
    def n(self) -> int:
        return len(self.state_names)


@dataclass(frozen=True)
class PolynomialModel:
    """A polytopic polynomial model of a (possibly non-polynomial) closed loop, for ``"sos"``.

    In the scaled coordinates ``xi = x / scale``: for every ``xi`` with ``g_j(xi) >= 0`` for all
    domain polynomials, the true ``dxi/dt`` lies in the convex hull of ``vertices[k](xi)``. A
    recast or a Taylor model with a bounded remainder gives such a model; ``remainder`` states the
    bound. An SOS certificate then proves ``{V <= rho}`` (inside the domain) is in the DOA.

    Attributes
    ----------
    vertices : tuple of tuple of Poly
        ``K >= 1`` polynomial vector fields, each of length n (exponent tuple -> coefficient).
    domain : tuple of Poly
        Polynomials ``g_j`` with the model valid on ``{g_j >= 0 for all j}``; empty: everywhere.
    scale : numpy.ndarray, shape (n,)
        State scaling, ``x = scale * xi`` (state units).
    remainder : str
        The statement of the approximation and its bound.
    """

    vertices: tuple
    domain: tuple = ()
    scale: np.ndarray = field(default_factory=lambda: np.ones(1))
    remainder: str = ""

    def __post_init__(self) -> None:
        if not self.vertices:
            raise ConfigError("PolynomialModel: vertices is empty; accepted: at least one vector field")
        n = len(self.vertices[0])
        if any(len(f) != n for f in self.vertices) or np.asarray(self.scale).shape != (n,):
            raise ConfigError(f"PolynomialModel: vertex lengths {[len(f) for f in self.vertices]} and scale shape "
                              f"{np.asarray(self.scale).shape}; accepted: all equal to n = {n}")
        if np.any(~(np.asarray(self.scale, dtype=float) > 0)):
            raise ConfigError(f"PolynomialModel: scale = {self.scale!r}; accepted: all > 0")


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
                    box: tuple[float, float] = (math.radians(10.0), 0.5), polynomialize: bool = False) -> ClosedLoop:
    """SMC steering balance (3.9) in closed loop with the stationary bicycle (3.8) or (3.5).

    Parameters
    ----------
    K, lam : float
        Gains of (3.9).
    form : {"simplified", "exact"}
        The plant: (3.8) or (3.5).
    box : (float, float)
        (max |phi_b| in rad, max |dphi_b| in rad/s), the analysis box.
    polynomialize : bool
        Attach a `PolynomialModel` (see `smc_polynomial_model`) so that ``"sos"`` applies; without it
        ``"sos"`` refuses the trigonometric, saturated closed loop.
    """
    from singletrack.models.stationary_bicycle import stationary_bicycle
    from singletrack.mpc.balance import SMCOptions, SlidingModeSteering

    model = stationary_bicycle(form=form)  # type: ignore[arg-type]
    ctrl = SlidingModeSteering(model, SMCOptions(K=K, lam=lam))
    x = ca.SX.sym("x", 2)
    f = ca.Function("smc_cl", [x], [model.f(x, ctrl.law(x), model.p_default)])
    lo, hi = np.array([-box[0], -box[1]]), np.array([box[0], box[1]])
    pm = smc_polynomial_model(K, lam, form, box) if polynomialize else None
    return ClosedLoop(f"stationary-bicycle[{form}]", ("phi_b", "dphi_b"), f, (lo, hi), np.zeros(2), None,
                      (model, model.p_default), {"controller": "SlidingModeSteering (3.9)", "K": K, "lam": lam,
                                                 "form": form}, pm)


def gyro_closed_loop(form: str = "velocity", options=None,
                     box: tuple[float, float, float] = (math.radians(6.0), 0.2, 0.8)) -> ClosedLoop:
    """Energy-shaping gyro balance (3.24)-(3.26) with (3.16) on the gyro bicycle (3.14)-(3.15) or (3.20).

    The attractor is the orbit (3.21)/(3.23) of amplitude ``phi_d``, not a point: ``distance`` is
    the amplitude error ``|A(x) - phi_d|`` (rad) with ``A(x) = acos(1 - E(x_b)/(m h_b b))`` the
    amplitude of the pendulum orbit (3.21) through ``x_b`` (energy E of Sec. 3.3.3). Sampling with
    ``tol`` (rad) then counts the initial states that settle on an orbit within ``tol`` of phi_d.

    Parameters
    ----------
    form : {"velocity", "simplified"}
    options : GyroOptions, optional
    box : (float, float, float)
        max |phi_b| (rad), max |dphi_b| (rad/s), max |s_w| (below s_w_max of (3.16)).
    """
    from singletrack.models.gyro_bicycle import gyro_bicycle
    from singletrack.mpc.balance import GyroEnergyShaping, GyroOptions

    model = gyro_bicycle(form=form)  # type: ignore[arg-type]
    ctrl = GyroEnergyShaping(model, options or GyroOptions())
    x = ca.SX.sym("x", 3)
    f = ca.Function("gyro_cl", [x], [model.f(x, ctrl.law(x), model.p_default)])
    m, h, b = ctrl._q
    E = ctrl.energy_error(x) + ctrl.E_d
    amp = ca.acos(ca.fmax(ca.fmin(1 - E / (m * h * b), 1), -1))
    dist = ca.Function("orbit_distance", [x], [ca.fabs(amp - ctrl.options.phi_d)])
    hi = np.array(box, dtype=float)
    return ClosedLoop(f"gyro-bicycle[{form}]", ("phi_b", "dphi_b", "s_w"), f, (-hi, hi), np.zeros(3), None,
                      (model, model.p_default),
                      {"controller": "GyroEnergyShaping (3.24)-(3.26)", "k1": ctrl.options.k1, "k2": ctrl.options.k2,
                       "b": ctrl.options.b, "phi_d": ctrl.options.phi_d, "form": form}, None, dist)


def rider_closed_loop(options=None, box: tuple[float, float, float, float] = (0.4, 1.0, 0.2, 1.0)) -> ClosedLoop:
    """Hierarchical SMC (6.5)-(6.10) on the rider-bicycle (6.4) with ``tau_h = 0``.

    With the NDOB configured (``options.gamma``) its ``S bw^2 / beta`` term is in the law and
    ``d_hat = 0`` exactly (see `HierarchicalSMC.law`), so the closed loop has the four plant states.

    Parameters
    ----------
    options : HSMCOptions, optional
        Default: Sec. 6.2.3 gains with gamma = 3 and ``switching=False``.
    box : 4 floats
        max |phi_b| (rad), |dphi_b| (rad/s), |phi_h| (rad), |dphi_h| (rad/s).
    """
    from singletrack.models.rider_bicycle import rider_bicycle
    from singletrack.mpc.balance import HierarchicalSMC, HSMCOptions

    model = rider_bicycle()
    o = options or HSMCOptions(switching=False)
    ctrl = HierarchicalSMC(model, o)
    x = ca.SX.sym("x", 4)
    f = ca.Function("hsmc_cl", [x], [model.f(x, ca.vertcat(ctrl.law(x), 0), model.p_default)])
    hi = np.array(box, dtype=float)
    return ClosedLoop("rider-bicycle", ("phi_b", "dphi_b", "phi_h", "dphi_h"), f, (-hi, hi), np.zeros(4), None,
                      None, {"controller": "HierarchicalSMC (6.9)-(6.10)" + (" + NDOB (6.6)" if o.gamma else ""),
                             "gamma": o.gamma, "switching": o.switching, "lam0": o.lam0, "K": o.K})


def smc_polynomial_model(K: float = 20.0, lam: float = 1.0, form: str = "simplified",
                         box: tuple[float, float] = (math.radians(10.0), 0.5)) -> PolynomialModel:
    """Polytopic polynomial model of the SMC closed loop on the unsaturated strip, for ``"sos"``.

    Where ``|phi_g| < phi_g_max`` (the strip (3.11)) the SMC (3.9) cancels f1 of (3.8) exactly,
    so on (3.8) the closed loop *is* the linear (3.10): ``phidd = -K/lam phi - (1/lam + K) phid``.
    On (3.5) f1 carries ``alpha(phi_g) = 1 - cos(2 xi phi_g / pi)`` instead of 0.05, which leaves
    ``c sin(phi) (alpha - 0.05)`` with ``c = m g R_t l_b / ((I_x + m h_b^2) l)``; with
    ``sin(phi) = phi sinc(phi)``, ``sinc in [sinc(r1), 1]`` on ``|phi| <= r1`` and
    ``alpha in [0, 1 - cos(2 xi phi_g_max / pi)]`` this is ``kappa phi``,
    ``kappa in [-0.05 c, (alpha_max - 0.05) c sinc(r1)]``: two vertices (3.5), one (3.8).

    The domain is a polynomial *inner* bound of the strip: with ``N(x) = -dphi - lam f1 - K s``,
    ``|N| <= phi_g_max lam f2``, and the alternating-series bounds ``|sin(phi) - phi| <= |phi|^3/6
    <= r1 phi^2 / 6`` and ``cos(phi) >= 1 - phi^2/2`` (valid for ``|phi| <= r1``), the strip contains
    ``{phi_g_max lam B (1 - phi^2/2) - lam A r1 phi^2/6 -+ l(x) >= 0, phi^2 <= r1^2}``, with
    ``f1 = A sin(phi)``, ``f2 = B cos(phi)`` and ``l(x) = -(lam A + K) phi - (1 + K lam) dphi`` the
    linear part of N. Coordinates are scaled by the box: ``x = (r1, r2) * xi``.

    A certified ``{V <= rho}`` is therefore an invariant subset of the strip on which (3.10)
    holds: the region where the assumptions of (3.11) really hold.
    """
    from singletrack.models.stationary_bicycle import stationary_bicycle
    from singletrack.mpc.balance import SMCOptions, SlidingModeSteering

    if form not in ("simplified", "exact"):
        raise ConfigError(f"smc_polynomial_model: form = {form!r}; accepted: 'simplified', 'exact'")
    model = stationary_bicycle(form="simplified")
    ctrl = SlidingModeSteering(model, SMCOptions(K=K, lam=lam))
    q = dict(zip(model.parameter_names, model.p_default))
    inertia = q["I_x"] + q["m"] * q["h_b"] ** 2
    from singletrack.models.stationary_bicycle import ALPHA_SIMPLIFIED as a0

    A = q["m"] * q["g"] / inertia * (q["h_b"] + a0 * q["R_t"] * q["l_b"] / q["l"])
    gain = q["l_t"] * math.cos(q["xi"]) - 12 * q["R_t"] * q["xi"] / math.pi**2 * (1 - math.sqrt(3) / 2)
    B = q["m"] * q["g"] * q["l_b"] / (inertia * q["l"]) * gain
    ug = ctrl.options.phi_g_max
    r1, r2 = float(box[0]), float(box[1])
    if not (0 < r1 < 1.0 and r2 > 0):
        raise ConfigError(f"smc_polynomial_model: box = {box!r}; accepted: 0 < phi_max < 1 rad (the Taylor "
                          "bounds are used below 1 rad), dphi_max > 0")
    c = q["m"] * q["g"] * q["R_t"] * q["l_b"] / (inertia * q["l"])
    if form == "exact":
        a_max = 1 - math.cos(2 * q["xi"] * ug / math.pi)
        kappas = (-a0 * c, (a_max - a0) * c * math.sin(r1) / r1)
    else:
        kappas = (0.0,)
    vertices = tuple(({(0, 1): r2 / r1}, {(1, 0): (-K / lam + kap) * r1 / r2, (0, 1): -(1 / lam + K)})
                     for kap in kappas)
    const = ug * lam * B
    quad = -(ug * lam * B / 2 + lam * A * r1 / 6) * r1**2
    lin = {(1, 0): -(lam * A + K) * r1, (0, 1): -(1 + K * lam) * r2}
    domain = tuple({(0, 0): const, (2, 0): quad, **{k: -sg * v for k, v in lin.items()}} for sg in (1.0, -1.0))
    domain += ({(0, 0): 1.0, (2, 0): -1.0},)
    text = ("strip (3.11) inner bound by |sin(phi) - phi| <= r1 phi^2/6, cos(phi) >= 1 - phi^2/2 on |phi| <= r1; "
            + ("exact (3.5): c sin(phi)(alpha - 0.05) = kappa phi, kappa in [%.5g, %.5g] 1/s^2" % kappas
               if form == "exact" else "simplified (3.8): closed loop exactly (3.10), no remainder"))
    return PolynomialModel(vertices, domain, np.array([r1, r2]), text)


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
    if system.distance is not None:
        dist = np.array(system.distance.map(XT.shape[0])(XT.T)).ravel()
    else:
        dist = np.max(np.abs(XT - system.equilibrium), axis=1)
    ok = np.all(np.isfinite(XT), axis=1) & (dist <= tol)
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
             "fraction_ci95": [float(max(centre - half, 0.0)), float(min(centre + half, 1.0))],
             "area_ci95": [float(max(centre - half, 0.0) * vol), float(min(centre + half, 1.0) * vol)],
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


def _sos_constraint(cp, p: Poly, n: int, dmin: int, dmax: int, clip: bool = False):
    """Gram constraint ``p = z' Q z, Q >= 0`` with z the monomials of degree dmin..dmax.

    ``clip``: dmax is clipped to half the degree of ``p`` (its terms that are not a numeric 0). A
    Gram row of a higher monomial has a zero diagonal: the feasible set is the same, but no Q is
    strictly positive definite, so no Gram margin exists. Unclipped is kept for exact polynomial
    systems (it is what the Van der Pol reference results were computed with).
    """
    live = [sum(k) for k, v in p.items() if not (isinstance(v, (int, float, np.floating)) and v == 0)]
    if clip and live:
        dmax = max(dmin, min(dmax, (max(live) + 1) // 2))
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
        import cvxpy as cp

        self.cp, self.fs, self.domain, self.n, self.deg, self.eps, self.solver = (
            cp, tuple(fs), tuple(domain), n, deg, eps, solver)
        self.f = self.fs[0]
        self.backoff = 0.9
        self.zL = _monomials(n, 1, ldeg // 2)
        fdeg = max(sum(k) for f in self.fs for fi in f for k in fi)
        self.half = (max(deg + fdeg - 1, ldeg + deg) + 1) // 2
        gdeg = max([sum(k) for g in self.domain for k in g] + [0])
        self.ghalf = (max(deg, gdeg) + 1) // 2
        self.xx: Poly = {tuple(2 * int(a == i) for a in range(n)): 1.0 for i in range(n)}
        self.clip = bool(self.domain)     # Gram bases clipped to the degree (see _sos_constraint)

    def decrease(self, V: Poly, L: Poly, r: float, f=None) -> Poly:
        f = self.f if f is None else f
        return _padd(_padd(_neg(_lie(V, f)), self.xx, -self.eps), _pmul(L, _padd(V, {(0,) * self.n: r}, -1.0)))

    def containment(self, V: Poly, s, r: float, g: Poly) -> Poly:
        """``g - s (r - V)`` (s a scalar, numeric or cvxpy)."""
        return _padd(g, _pmul({(0,) * self.n: s}, _padd({(0,) * self.n: r}, V, -1.0)), -1.0)

    def _conditions(self, V: Poly, mult, r: float):
        """(name, polynomial, dmin, dmax) of the level-r conditions for multipliers ``mult = (QLs, ss)``."""
        QLs, ss = mult
        out = [(f"decrease[{k}]", self.decrease(V, _gram_poly(QL, self.zL), r, f), 1, self.half)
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
            Q, z, _, c = _sos_constraint(cp, e, self.n, dmin, dmax, self.clip)
            cons += c
            grams.append((Q, len(z)))
        if margin:
            t = cp.Variable()
            prob = cp.Problem(cp.Maximize(t), cons + [Q >> t * np.eye(m) for Q, m in grams] + [t <= 1e-3])
        else:
            prob = cp.Problem(cp.Minimize(0), cons)
        if _solve(prob, self.solver) != "optimal":
            return None
        if prob.status != "optimal" or (margin and (prob.value is None or prob.value < -1e-9)):
            return None
        return [QL.value.copy() for QL in QLs], [max(float(s.value), 0.0) for s in ss]

    def rho_step(self, V: Poly, hi_r: float, steps: int = 16):
        """Largest certified level by bisection on [0, hi_r]: (rho, multipliers at the backed-off level)."""
        top, lo_r, best = hi_r, 0.0, None
        for _ in range(steps):
            r = 0.5 * (lo_r + hi_r)
            if self.multiplier(V, r) is not None:
                lo_r, best = r, r
            else:
                hi_r = r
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
            for _ in range(steps):
                r = 0.5 * (lo_r + hi_r)
                if self.multiplier(V, r) is not None:
                    lo_r, best = r, r
                else:
                    hi_r = r
        mult = self.multiplier(V, self.backoff * best, margin=True)
        return (best, mult) if mult is not None else None

    def v_step(self, mult, points: np.ndarray, level: float = 1.0):
        """New V (level 1) with the multipliers fixed: minimize the mean of V over ``points``.

        ``mult`` are the multipliers found at ``level`` for the current V; ``V / level`` has level 1
        with the same ``L_k`` (and a weaker eps term) and the domain multipliers ``s_j * level``.
        """
        cp = self.cp
        mult = (mult[0], [s * level for s in mult[1]])
        mons = _monomials(self.n, 2, self.deg)
        c = cp.Variable(len(mons))
        Vp: Poly = {m: c[i] for i, m in enumerate(mons)}
        _, _, _, cons = _sos_constraint(cp, _padd(Vp, self.xx, -self.eps), self.n, 1, self.deg // 2, self.clip)
        for _, e, dmin, dmax in self._conditions(Vp, mult, 1.0):
            cons += _sos_constraint(cp, e, self.n, dmin, dmax, self.clip)[3]
        Mon = np.array([np.prod(points ** np.array(m), axis=1) for m in mons]).T
        prob = cp.Problem(cp.Minimize(cp.sum(Mon @ c) / len(points)), cons)
        if _solve(prob, self.solver) != "optimal":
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
        conds = [("positivity", _padd(V, self.xx, -self.eps), 1, self.deg // 2)]
        conds += self._conditions(V, (QLs, ss), r)
        for name, e, dmin, dmax in conds:
            if len(self.fs) == 1 and name == "decrease[0]":
                name = "decrease"                                   # the single-field key of earlier versions
            Q, z, pairs, cons = _sos_constraint(cp, e, self.n, dmin, dmax, self.clip)
            t = cp.Variable()
            prob = cp.Problem(cp.Maximize(t), cons + [Q >> t * np.eye(len(z)), t <= 1.0])
            _solve(prob, self.solver)
            out[name] = _check_gram(e, Q.value, z, pairs) if Q.value is not None else {"passed": False}
        # the multipliers are used as given (rounding of Q_L or s only moves the identity, which the
        # residuals above measure); they must be PSD / nonnegative themselves
        lamL = min([float(np.linalg.eigvalsh(QL).min()) if QL.size else 0.0 for QL in QLs])
        out["multiplier"] = {"lambda_min": lamL, "passed": bool(lamL >= -1e-12)}
        if ss:
            out["domain_multipliers"] = {"s": [float(s) for s in ss], "passed": bool(min(ss) >= 0)}
        return out


def _polynomial_model(system: ClosedLoop) -> PolynomialModel:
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


def _sos(system: ClosedLoop, **kw) -> Region:
    pm = _polynomial_model(system)
    _check_kw("sos", kw, {"degree", "multiplier_degree", "iterations", "solver", "eps", "n_area", "grow", "backoff",
                       "v_grid"})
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
    V = _gram_poly(solve_continuous_lyapunov(A.T, -np.eye(n)), unit)          # linearization's quadratic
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
            S = G[_peval(V, G) <= grow * level]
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
            history, start = h2 + history, "searched quadratic (degree 2, then degree %d)" % deg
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
        ok = _peval(V, X) <= rho_c
        # the model (and so the certificate) only speaks for its domain; the level set is inside it
        for g in pm.domain:
            ok &= _peval(g, X) >= 0
        return ok

    n_area = int(kw.get("n_area", 401))
    area, _, _, bnd = _grid_area(member, lo, hi, n_area) if n == 2 else (float("nan"), None, None, np.zeros((0, n)))
    stats = {"degree": deg, "multiplier_degree": ldeg, "rho": rho_c, "rho_history": [float(h) for h in history],
             "V": {str(k): v for k, v in V.items()}, "checks": checks, "solver": solver, "eps": eps,
             "coordinates": "x / scale" if np.any(scale != 1) else "x", "scale": scale.tolist(),
             "n_vertices": len(pm.vertices), "n_domain": len(pm.domain), "remainder": pm.remainder,
             "start": start}
    return Region("sos", system.name, member, bnd, area, certified, stats, wall)

# ============================================================================ reachability
def _reachability(system: ClosedLoop, **kw) -> Region:
    if system.open_loop is None:
        raise ConfigError(f"estimate_region(method='reachability'): system {system.name!r} has no open-loop "
                          "model with inputs; accepted: a ClosedLoop with open_loop=(Model, p)")
    _check_kw("reachability", kw, {"n_rays", "horizon", "intervals", "tol", "bisections", "approach"})
    approach = kw.get("approach", "ocp")
    if approach == "ocp":
        return _reachability_ocp(system, **{k: v for k, v in kw.items() if k not in ("approach", "bisections",
                                                                                       "tol")})
    if approach != "bisection":
        raise ConfigError(f"reachability: approach = {approach!r}; accepted: 'bisection', 'ocp'")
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
    pts, area, member = _star_polygon(pts)

    stats = {"n_rays": n_rays, "horizon": T, "intervals": N, "bisections": nb,
             "note": "star-shaped polygon through the ray bisection points; per-ray fixed-horizon "
                     "min-energy OCP (casadi Opti + Ipopt) with |u| at the model bounds and x(T) = 0"}
    return Region("reachability", system.name, member, pts, area, False, stats, wall)


def _star_polygon(points) -> tuple[np.ndarray, float, Callable[[np.ndarray], np.ndarray]]:
    """The polygon through ray end points: vertices (n, 2), its area (shoelace) and a membership test."""
    from matplotlib.path import Path

    pts = np.array(points, dtype=float)
    area = float(0.5 * abs(np.dot(pts[:, 0], np.roll(pts[:, 1], -1)) - np.dot(pts[:, 1], np.roll(pts[:, 0], -1))))
    poly = Path(pts)

    def member(Xq):
        return poly.contains_points(np.atleast_2d(np.asarray(Xq, dtype=float)))

    return pts, area, member


def _reachability_ocp(system: ClosedLoop, **kw) -> Region:
    """Maximal region by one OCP per ray with the shared OCP layer (`singletrack.ocp.OCP`).

    For a ray ``x0 = r d`` (d reaching the box edge at r = 1) the OCP is
    ``max r  s.t.  xdot = f(x, u, p), u in the Model bounds, x(0) = r d, 0 <= r <= 1, x(T) = 0``,
    written as the boundary constraints ``d_perp . x(0) = 0`` (on the ray) and
    ``0 <= d . x(0) / |d|^2 <= 1`` with the Mayer cost ``-d . x(0) / |d|^2`` (Radau collocation,
    Ipopt). A small control-energy term ``1e-6 int |u|^2`` makes the optimal control unique.
    The polygon through the per-ray optima is the region; a failed OCP leaves its ray at r = 0
    (counted in the statistics).
    """
    from singletrack.ocp.ocp import OCP
    from singletrack.ocp.transcription import TranscriptionOptions

    model, p = system.open_loop
    if system.n != 2:
        raise ConfigError(f"reachability(approach='ocp'): system {system.name!r} has n = {system.n}; accepted: 2 "
                          "(rays in the plane)")
    n_rays = int(kw.get("n_rays", 48))
    T, N = float(kw.get("horizon", 8.0)), int(kw.get("intervals", 40))
    lo, hi = system.box
    names = system.state_names
    t0 = time.perf_counter()
    pts, status, iters = [], [], []
    for th in np.linspace(0, 2 * np.pi, n_rays, endpoint=False):
        d = np.array([math.cos(th), math.sin(th)]) * hi
        d = d / np.max(np.abs(d) / hi)                                  # on the box edge
        dn = d / float(d @ d)
        ocp = OCP(model, N, final_time=T, p=p, transcription=TranscriptionOptions(method="radau", degree=3),
                  x_scale=dict(zip(names, hi)))
        ocp.set_state_bounds(**{nm: (-10 * h, 10 * h) for nm, h in zip(names, hi)})
        ocp.fix_final(**{nm: 0.0 for nm in names})
        # on the ray: the cross product of d and x(0), both in box-scaled coordinates, vanishes
        ocp.add_boundary_constraint(lambda x0, xT, TT: ca.vertcat(
            d[0] / hi[0] * x0[1] / hi[1] - d[1] / hi[1] * x0[0] / hi[0], ca.dot(ca.DM(dn), x0)),
            [0.0, 0.0], [0.0, 1.0], name="ray")
        ocp.set_mayer(lambda x0, xT, TT: -ca.dot(ca.DM(dn), x0))
        ocp.set_lagrange(lambda x, u, pp: 1e-6 * ca.sumsqr(u))
        res = ocp.solve("ipopt", {"max_iter": 500, "tol": 1e-9})
        r = float(dn @ res.x[0]) if res.success else 0.0
        status.append(res.status.value)
        iters.append(int(res.iterations))
        pts.append(max(r, 0.0) * d)
    wall = time.perf_counter() - t0
    pts, area, member = _star_polygon(pts)

    stats = {"n_rays": n_rays, "horizon": T, "intervals": N, "approach": "ocp",
             "statuses": {s_: status.count(s_) for s_ in set(status)}, "iterations_total": int(sum(iters)),
             "note": "star-shaped polygon through per-ray max-radius OCPs (singletrack.ocp.OCP, Radau 3, Ipopt) "
                     "with u in the model bounds and x(T) = 0"}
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
        reachability: ``approach`` ("ocp": one max-radius OCP per ray on `singletrack.ocp.OCP`, default;
        "bisection": bisection per ray with a min-energy Opti feasibility problem), ``n_rays``,
        ``horizon`` (s), ``intervals``, ``tol`` and ``bisections`` (bisection only).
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
