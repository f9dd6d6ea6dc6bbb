"""Interval schemes of direct transcription: Radau collocation, Hermite-Simpson, multiple shooting.

Each scheme turns the ODE ``xdot = f(x, u, p)`` on one mesh interval of
length ``h`` (control ``u`` held constant over the interval) into

* ``n_helper`` helper variables (collocation states), shape (n_helper,);
* the interval's end state ``x_end(x_k, u_k, z_k, h, p)``: the OCP closes the
  gap with ``x_{k+1} - x_end = 0``, an *explicit* map of the stage's
  variables, as FATROP and HPIPM need;
* equality residuals ``r(x_k, u_k, z_k, h, p) = 0`` (collocation equations),
  scaled by the state scale;
* the quadrature of a Lagrange integrand over the interval;
* the states at which path constraints are imposed (``x_k`` and the
  interior collocation states), with their position in the interval.

Schemes
-------
``radau`` (degree d)
    Legendre-Gauss-Radau collocation (Radau IIA, order 2d-1 at the mesh
    nodes): helpers ``z_1..z_d`` at the Radau points ``tau_j`` of (0, 1];
    ``z_d`` is the end state.  Equations ``sum_r C[r, j] X_r = h f(z_j, u)``
    with ``X_0 = x_k`` and ``C`` the derivatives of the Lagrange basis.
``hermite-simpson``
    Separated Hermite-Simpson (order 4): helpers ``x_m`` (midpoint) and
    ``x_e`` (end); ``x_e = x_k + h/6 (f_k + 4 f_m + f_e)``,
    ``x_m = (x_k + x_e)/2 + h/8 (f_k - f_e)``.
``multiple-shooting``
    No helpers; ``x_end`` is RK4 with ``substeps`` steps (order 4) or
    CVODES (tolerances of `TranscriptionOptions`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from singletrack._validate import integer, one_of, positive

__all__ = ["TranscriptionOptions", "IntervalScheme", "build_interval", "collocation_coefficients"]

Method = Literal["radau", "hermite-simpson", "multiple-shooting"]
_METHODS = ("radau", "hermite-simpson", "multiple-shooting")


@dataclass(frozen=True)
class TranscriptionOptions:
    """How each mesh interval is transcribed.

    Attributes
    ----------
    method : {"radau", "hermite-simpson", "multiple-shooting"}
    degree : int
        Radau collocation degree d (1..9); ignored otherwise.
    integrator : {"rk4", "cvodes"}
        Multiple-shooting integrator.
    substeps : int
        RK4 steps per interval (multiple shooting).
    abstol, reltol : float
        CVODES tolerances (multiple shooting).
    residual : {"difference", "rate"}
        How the collocation equations (Radau, Hermite-Simpson) are written as
        rows: ``"difference"`` (default) ``sum_r C[r, j] X_r - h f(z_j, u) = 0``,
        rows of size O(h) whose Jacobian is O(1) in the states and O(h) in the
        controls; ``"rate"`` the same rows divided by ``h``,
        ``sum_r C[r, j] X_r / h - f(z_j, u) = 0`` (O(1/h) in the states, O(1)
        in the controls).  The NLP's feasible set and optimum are the same; the
        rows' multipliers are divided by h and Ipopt's path changes.  With
        ``"difference"`` MUMPS' threshold pivoting degenerates on the agile-eight lap
        from N = 400 (1.7 million delayed pivots in one factorization; ``"rate"``:
        see docs/reproduction.md, "OCP at scale, sixth session").
    """

    method: Method = "radau"
    degree: int = 3
    integrator: Literal["rk4", "cvodes"] = "rk4"
    substeps: int = 1
    abstol: float = 1e-10
    reltol: float = 1e-10
    residual: Literal["difference", "rate"] = "difference"

    def __post_init__(self) -> None:
        one_of("TranscriptionOptions.method", self.method, _METHODS)
        one_of("TranscriptionOptions.residual", self.residual, ("difference", "rate"))
        integer("TranscriptionOptions.degree", self.degree, minimum=1, maximum=9)
        one_of("TranscriptionOptions.integrator", self.integrator, ("rk4", "cvodes"))
        integer("TranscriptionOptions.substeps", self.substeps, minimum=1)
        for name in ("abstol", "reltol"):
            positive(f"TranscriptionOptions.{name}", getattr(self, name))

    @property
    def label(self) -> str:
        rate = "-rate" if self.residual == "rate" and self.method != "multiple-shooting" else ""
        if self.method == "radau":
            return f"radau{self.degree}{rate}"
        if self.method == "multiple-shooting":
            return f"ms-{self.integrator}" + (f"x{self.substeps}" if self.integrator == "rk4" else "")
        return f"hermite-simpson{rate}"


@dataclass(frozen=True)
class IntervalScheme:
    """One interval's transcription as CasADi functions.

    Attributes
    ----------
    n_helper : int
        Helper variables per interval.
    n_residual : int
        Equality residuals per interval.
    step : casadi.Function
        ``(x, u, z, h, p) -> (x_end, residual, quad)``; shapes (n_x,1),
        (n_u,1), (n_helper,1), (1,1), (n_p,1) -> (n_x,1), (n_residual,1), (1,1).
    points : casadi.Function
        ``(x, z) -> X`` with X of shape (n_x, n_points): states at which path
        constraints are imposed, ``x_k`` first.
    tau : numpy.ndarray, shape (n_points,)
        Their positions in the interval, fractions of h in [0, 1).
    helper_tau : numpy.ndarray, shape (n_helper // n_x,)
        Positions of the helper states (for initial guesses).
    """

    n_helper: int
    n_residual: int
    step: ca.Function
    points: ca.Function
    tau: np.ndarray
    helper_tau: np.ndarray


def collocation_coefficients(degree: int, scheme: str = "radau") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Collocation points, derivative matrix and quadrature weights on [0, 1].

    Returns
    -------
    tau : numpy.ndarray, shape (d+1,)
        ``0`` followed by the d collocation points.
    C : numpy.ndarray, shape (d+1, d+1)
        ``C[r, j] = dL_r/dtau (tau_j)``, L_r the Lagrange basis on ``tau``.
    B : numpy.ndarray, shape (d+1,)
        Quadrature weights ``int_0^1 L_r``.
    """
    tau = np.array([0.0] + list(ca.collocation_points(degree, scheme)))
    d = degree
    C = np.zeros((d + 1, d + 1))
    B = np.zeros(d + 1)
    for r in range(d + 1):
        poly = np.poly1d([1.0])
        for s in range(d + 1):
            if s != r:
                poly *= np.poly1d([1.0, -tau[s]]) / (tau[r] - tau[s])
        dpoly = np.polyder(poly)
        C[r, :] = dpoly(tau)
        B[r] = np.polyint(poly)(1.0)
    return tau, C, B


def build_interval(options: TranscriptionOptions, f: ca.Function, lagrange: ca.Function | None,
                   x_scale: np.ndarray) -> IntervalScheme:
    """Build the interval scheme of ``options`` for ``xdot = f(x, u, p)``.

    Parameters
    ----------
    options : TranscriptionOptions
    f : casadi.Function
        ``f(x, u, p) -> xdot``.
    lagrange : casadi.Function or None
        ``L(x, u, p) -> scalar`` integrand of the Lagrange cost.
    x_scale : numpy.ndarray, shape (n_x,)
        Residuals of the collocation equations are divided by it.
    """
    nx, nu, npar = f.size1_in(0), f.size1_in(1), f.size1_in(2)
    X = ca.SX.sym("x", nx)
    U = ca.SX.sym("u", nu)
    P = ca.SX.sym("p", npar)
    H = ca.SX.sym("h")
    Lf = lagrange if lagrange is not None else ca.Function("L0", [X, U, P], [ca.SX(0)])
    inv_scale = ca.DM(1.0 / np.asarray(x_scale, dtype=float))
    # "rate": the collocation rows divided by h (TranscriptionOptions.residual)
    row = (lambda r: r / H) if options.residual == "rate" else (lambda r: r)
    m = options.method
    if m == "radau":
        d = options.degree
        tau, C, B = collocation_coefficients(d, "radau")
        Z = ca.SX.sym("z", nx * d)
        Xs = [X] + [Z[j * nx:(j + 1) * nx] for j in range(d)]
        res, quad = [], 0
        for j in range(1, d + 1):
            xp = sum(C[r, j] * Xs[r] for r in range(d + 1))
            res.append((xp - H * f(Xs[j], U, P)) * inv_scale)
            quad += B[j] * H * Lf(Xs[j], U, P)
        step = ca.Function("radau_step", [X, U, Z, H, P], [Xs[d], row(ca.vertcat(*res)), quad],
                           ["x", "u", "z", "h", "p"], ["x_end", "residual", "quad"])
        pts = ca.Function("radau_points", [X, Z], [ca.horzcat(*Xs[:d])])
        return IntervalScheme(nx * d, nx * d, step, pts, tau[:d].copy(), tau[1:].copy())
    if m == "hermite-simpson":
        Z = ca.SX.sym("z", 2 * nx)
        xm, xe = Z[:nx], Z[nx:]
        fk, fm, fe = f(X, U, P), f(xm, U, P), f(xe, U, P)
        r1 = (xe - X - H / 6 * (fk + 4 * fm + fe)) * inv_scale
        r2 = (xm - (X + xe) / 2 - H / 8 * (fk - fe)) * inv_scale
        quad = H / 6 * (Lf(X, U, P) + 4 * Lf(xm, U, P) + Lf(xe, U, P))
        step = ca.Function("hs_step", [X, U, Z, H, P], [xe, row(ca.vertcat(r1, r2)), quad],
                           ["x", "u", "z", "h", "p"], ["x_end", "residual", "quad"])
        pts = ca.Function("hs_points", [X, Z], [ca.horzcat(X, xm)])
        return IntervalScheme(2 * nx, 2 * nx, step, pts, np.array([0.0, 0.5]), np.array([0.5, 1.0]))
    # multiple shooting: the Lagrange integrand rides along as an extra state q
    Z = ca.SX.sym("z", 0)
    pts = ca.Function("ms_points", [X, Z], [X])
    if options.integrator == "rk4":
        n = options.substeps
        hs = H / n
        xk, q = X, 0
        for _ in range(n):
            k1, l1 = f(xk, U, P), Lf(xk, U, P)
            x2 = xk + hs / 2 * k1
            k2, l2 = f(x2, U, P), Lf(x2, U, P)
            x3 = xk + hs / 2 * k2
            k3, l3 = f(x3, U, P), Lf(x3, U, P)
            x4 = xk + hs * k3
            k4, l4 = f(x4, U, P), Lf(x4, U, P)
            xk = xk + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q = q + hs / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
        step = ca.Function("rk4_step", [X, U, Z, H, P], [xk, ca.SX(0, 1), q],
                           ["x", "u", "z", "h", "p"], ["x_end", "residual", "quad"])
        return IntervalScheme(0, 0, step, pts, np.array([0.0]), np.zeros(0))
    # CVODES on the unit interval with time scaled by h: dx/dtau = h f
    dae = {"x": X, "p": ca.vertcat(U, P, H), "ode": H * f(X, U, P), "quad": H * Lf(X, U, P)}
    integ = ca.integrator("ms_cvodes", "cvodes", dae, 0.0, 1.0,
                          {"abstol": options.abstol, "reltol": options.reltol})
    Xm, Um, Zm, Hm, Pm = (ca.MX.sym(n, s) for n, s in (("x", nx), ("u", nu), ("z", 0), ("h", 1), ("p", npar)))
    out = integ(x0=Xm, p=ca.vertcat(Um, Pm, Hm))
    step = ca.Function("cvodes_step", [Xm, Um, Zm, Hm, Pm], [out["xf"], ca.MX(0, 1), out["qf"]],
                       ["x", "u", "z", "h", "p"], ["x_end", "residual", "quad"])
    return IntervalScheme(0, 0, step, pts, np.array([0.0]), np.zeros(0))
