"""Nonlinear MPC path following (model-predictive contouring control) of the Ch.2 motorcycle, a `Controller`.

`NMPCTracking` (`singletrack.mpc.nmpc`) tracks a reference in *time*: on the agile "8" (2.67) with
the path parameter taken as time it must fly the curve at ``d tau/dt = 1``, which needs 19.4 m/s^2
of lateral acceleration (63 deg of roll), beyond the 55 deg roll bound, and it falls (issue 5).
The velocity field of §2.6.2 (`singletrack.mpc.velocity_field`) avoids this by *self-pacing*: it
slows the path parameter down when the error grows (2.65).  `NMPCPathFollowing` self-paces
optimally: the path parameter ``s`` becomes a state of the prediction model,

    s_{k+1} = s_k + dt v_s,k + dt^2/2 a_s,k,     v_s,k+1 = v_s,k + dt a_s,k,

with ``v_s = ds/dt`` bounded to ``[0, v_s,max]`` (so ``s`` never decreases) and its rate ``a_s`` a
control; the NMPC chooses how fast to progress along the path together with steering and slips,
subject to the same roll, steering, steering-rate, slip-ratio and lateral-slip bounds as
`NMPCTracking` (`NMPCLimits`).  This is the contouring formulation of Lam, Manzie & Good
(CDC 2010) and Liniger, Domahidi & Morari (OCAM 2015), with the progress reward written in
least-squares form so that the real-time iteration keeps its Gauss-Newton Hessian.

Errors (contouring and lag)
---------------------------
With the path point ``P(s)`` and its unit tangent ``t(s) = P'(s)/|P'(s)|``, and ``e = p - P(s)``
the offset of the rear contact ``p = (X, Y)`` (m)::

    e_lag = t(s) . e                        (along the tangent; > 0: ahead of P(s))
    e_con = t(s) x e = t_x e_y - t_y e_x    (normal; > 0: e is t turned +90 deg about z)

so that ``e_con^2 + e_lag^2 = |e|^2``; at the projection of ``p`` on the path (``e_lag = 0``)
``e_con`` is the signed distance to the path.  Inside the OCP the path is expanded to second
order around the warm start's ``s_bar_k`` of each node (``delta = s - s_bar_k``)::

    P(s) ~ P + P' delta + P'' delta^2 / 2,    t(s) ~ (P' + P'' delta) / |P' + P'' delta|

(`contouring_lag_errors`).  The RTI linearizes at ``delta = 0``, where the expansion gives the
exact errors and their exact first derivatives: the Gauss-Newton QP is the one of the exact path,
for any path with ``evaluate(s, order)`` (no symbolic path needed).  In mode ``"nlp"`` the
expansion is exact only at the warm start; its error is O(delta^3), delta being at most the
plan's drift within one step.  The heading target is expanded
the same way, ``psi_P(s) ~ psi_P(s_bar) + delta (P' x P'')/|P'|^2``.

Cost (a sum of squares, stage terms times dt), per node k::

    w_con e_con^2 + w_lag e_lag^2 + w_prog (v_s - v_s,ref)^2 + w_acc a_s^2 + w_eps |eps|^2
    + w_speed (v_rx - v_s |P'|)^2 + w_heading (psi - psi_P)^2
    + w_roll (phi_b - atan(kappa (v_s |P'|)^2 / g))^2 + w_roll_rate dphi_b^2
    + sum_j w_u,j u_j^2 + sum_j w_du,j (u_j - u_j,prev)^2

plus terminal contouring, lag, heading, roll and roll-rate terms; ``eps = (eps_slip, eps_roll) >= 0``
(controls) are the slacks of the soft constraints ``|lambda_feq|, |lambda_req| <= lateral_slip_max +
eps_slip`` and ``|phi_b| <= roll_max + eps_roll`` on nodes 1..N-1 (`PathFollowingOptions.slack_weight`:
hard ones made the QPs infeasible on agile-eight, and the failures cascaded into a fall).  The
progress term is the least-squares form of the contouring-control reward: ``w (v_s - v_ref)^2 = -2 w v_ref v_s + w v_s^2
+ const`` is a linear reward on progress ``-2 w v_ref v_s`` plus a quadratic regularization; with
``v_ref`` at or above what the bounds allow it pushes the vehicle as fast as the roll and slip
constraints permit.  ``v_s,ref = 1`` is the reference's own timing (the path parameter of
(2.66)-(2.67) is the time of the nominal traversal).

The path state
--------------
``s`` is not measured: like the velocity field's ``tau`` (Remark 2.6) it is a state of the
controller, carried from step to step by the plan (node 0 of the shifted plan), so its progress is
monotone.  At `reset` it starts at the projection of the initial position on the path
(`PathFollowingOptions.s0` overrides it).  After `NMPCOptions.reinit_after` failed steps the plan
is rebuilt along the path, from the forward projection of the measured position.

Solvers, warm start and fallback are those of `NMPCTracking`, through the same
`MultipleShootingProblem` (by composition: this module uses only the public API of
`singletrack.mpc.nmpc`).  ``NMPCOptions.weights.position``/``terminal_position`` are not used
(the contouring and lag weights of `PathFollowingOptions` replace them); the other weights are.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import motorcycle_info
from singletrack.models.core import Model
from singletrack.mpc.codegen import rk4_sensitivities
from singletrack.mpc.nmpc import MultipleShootingProblem, NMPCOptions
from singletrack.ocp.paths import require_continuity
from singletrack.ocp.transcription import TranscriptionOptions, build_interval

__all__ = ["PathFollowingOptions", "NMPCPathFollowing", "contouring_lag_errors", "project_on_path"]

NPAR = 8  # per-node path parameters: s_bar, X, Y, X', Y', X'', Y'', unwrapped heading

#: A QP step whose result leaves the variable bounds by more than this many times
#: `NMPCOptions.qp_tolerance` (in the variables' units: rad, m/s, 1) is a failed step.  OSQP meets
#: bounds to about its eps (1e-4 by default, 3e-5 seen); qrqp returned "success" with steps 0.3 past
#: the slip-ratio bounds and 2 rad past the roll bound (an infeasible QP), which this catches.
BOUND_TOLERANCE_FACTOR = 10.0

_BACKUP_QP_OPTIONS = {
    "proxqp": {"proxqp": {"max_iter": 1000, "eps_abs": 1e-7, "backend": "sparse"}, "error_on_fail": False},
    "osqp": {"osqp": {"verbose": False, "max_iter": 20000, "polish": True}, "error_on_fail": False},
    "qrqp": {"print_iter": False, "print_header": False, "error_on_fail": False},
}


def contouring_lag_errors(X, Y, P, dP, ddP, delta=0.0):
    """Contouring and lag errors of a point with respect to a path expanded around ``s_bar``.

    Works on floats, numpy arrays (broadcast) and CasADi symbols alike.

    Parameters
    ----------
    X, Y : float or array or casadi.SX
        Position of the point, m.
    P, dP, ddP : sequence of two
        Path point ``P(s_bar)`` (m) and its first two derivatives with respect to the path
        parameter (m per unit of s, m per unit of s^2).
    delta : float or casadi.SX
        ``s - s_bar``; the path is expanded to second order in it (module docstring).

    Returns
    -------
    e_con, e_lag : same type as the inputs
        Contouring error (normal to the tangent, > 0 where the offset is the tangent turned by
        +90 deg about z: to the right of the direction of travel in the SAE axes X forward, Y right,
        z down) and lag error (along the tangent, > 0 ahead of ``P(s)``), m.
    """
    px = P[0] + dP[0] * delta + 0.5 * ddP[0] * delta**2
    py = P[1] + dP[1] * delta + 0.5 * ddP[1] * delta**2
    tx = dP[0] + ddP[0] * delta
    ty = dP[1] + ddP[1] * delta
    nt = (tx**2 + ty**2) ** 0.5
    ex, ey = X - px, Y - py
    return (tx * ey - ty * ex) / nt, (tx * ex + ty * ey) / nt


def project_on_path(path, X: float, Y: float, lo: float, hi: float, samples: int = 400) -> float:
    """Path parameter in ``[lo, hi]`` of the path point nearest to ``(X, Y)`` (m).

    A grid of ``samples`` points, then Newton's method on ``(p - P(s)) . P'(s) = 0`` kept inside
    the bracketing grid cell.

    Parameters
    ----------
    path : object with ``evaluate(s, order)`` -> ``(order+1, 2)`` (or ``(order+1, n, 2)``)
    X, Y : float
        Position, m.
    lo, hi : float
        Search interval of the path parameter, ``lo <= hi``.
    samples : int

    Returns
    -------
    float
    """
    if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
        raise ConfigError(f"project_on_path: interval [{lo!r}, {hi!r}]; accepted: finite lo <= hi")
    if hi == lo:
        return float(lo)
    grid = np.linspace(lo, hi, int(samples))
    pts = np.asarray(path.evaluate(grid, 0), dtype=float)[0]
    i = int(np.argmin(np.hypot(pts[:, 0] - X, pts[:, 1] - Y)))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    s = float(grid[i])
    for _ in range(20):
        d = np.asarray(path.evaluate(s, 2), dtype=float)
        e = np.array([X, Y]) - d[0]
        g = -e @ d[1]  # derivative of |e|^2 / 2 in s
        h = d[1] @ d[1] - e @ d[2]
        step = -g / h if h > 0 else -np.sign(g) * (b - a) / 4
        s_new = min(max(s + step, a), b)
        if abs(s_new - s) < 1e-12 * max(1.0, abs(s)):
            s = s_new
            break
        s = s_new
    return float(s)


@dataclass(frozen=True)
class PathFollowingOptions:
    """The path-following part of `NMPCPathFollowing` (the rest is `NMPCOptions`).

    Attributes
    ----------
    progress_rate : float
        Desired progress ``v_s,ref = ds/dt``, (unit of s)/s; 1 is the reference's own timing.
    progress_rate_max : float
        Upper bound of ``v_s`` (lower bound 0: the path parameter never decreases).
    progress_acceleration_max : float
        Bound of ``|a_s| = |dv_s/dt|``, (unit of s)/s^2.
    contouring, lag : float
        Stage weights of ``e_con^2``, ``e_lag^2``, 1/(m^2 s).
    terminal_contouring, terminal_lag : float
        Terminal weights, 1/m^2.
    progress : float
        Weight of ``(v_s - v_s,ref)^2`` (the progress reward, module docstring).
    progress_acceleration : float
        Weight of ``a_s^2``.
    slack_weight : float
        Weight of ``eps_slip^2 + eps_roll^2``, the slacks of the soft constraints ``|lambda_feq|,
        |lambda_req| <= lateral_slip_max + eps_slip`` and ``|phi_b| <= roll_max + eps_roll`` (nodes
        1..N-1; node N has the terminal roll cost only), 1/s (slip: 1, roll: rad).  Soft constraints keep
        the QP feasible when a disturbance pushes the plan past a limit.  Measured on agile-eight
        (N = 40, seed 0): hard slip constraints made OSQP fail ("maximum iterations reached",
        "solved inaccurate") on 32 of the first 50 steps; with soft slips but a hard roll bound the
        QPs turned infeasible from ~2 s and the motorcycle fell at 3-6 s; both soft: 0 fallbacks in
        7 s.  Weight 1e6 made OSQP fail again (ill-conditioned QP); 1e4 prices a slip excess of 0.01
        like a contouring error of 0.3 m.  0 makes both hard (the roll bound then a state bound on
        nodes 1..N, as in `NMPCTracking`).  The steering bound stays hard.
    backup_qpsol : str or None
        A second `casadi.conic` plugin that re-solves the same QP when the first (`NMPCOptions.qpsol`)
        fails, before the step counts as a failure (mode "rti"); None: no second try.  Measured on
        agile-eight (N = 40, seed 0, hard roll bound): OSQP reached its 4000 iterations on most steps
        from t = 1.9 s, and proxqp solved about half of those QPs.  With the soft bounds the second
        try ran on 1 of 993 steps of two agile-eight laps (bench/nmpc_path.py), and made it succeed.
    s0 : float or None
        Initial path parameter; None: the projection of the initial position on the path, searched
        over ``[0, search_span]``.
    search_span : float or None
        Range of the initial projection; None: the path's ``period`` (it must have one then).
    reproject_window : float
        Forward window (in s) of the re-projection when the plan is re-initialized.
    """

    progress_rate: float = 1.0
    progress_rate_max: float = 1.5
    progress_acceleration_max: float = 2.0
    contouring: float = 10.0
    lag: float = 10.0
    terminal_contouring: float = 50.0
    terminal_lag: float = 50.0
    progress: float = 10.0
    progress_acceleration: float = 1.0
    slack_weight: float = 1e4
    backup_qpsol: str | None = "proxqp"
    s0: float | None = None
    search_span: float | None = None
    reproject_window: float = 2.0

    def __post_init__(self) -> None:
        for name in ("progress_rate_max", "progress_acceleration_max"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ConfigError(f"PathFollowingOptions.{name} = {v!r}; accepted: finite > 0")
        if not (0 <= self.progress_rate <= self.progress_rate_max):
            raise ConfigError(f"PathFollowingOptions.progress_rate = {self.progress_rate!r}; accepted: "
                              f"0 <= progress_rate <= progress_rate_max = {self.progress_rate_max!r}")
        for name in ("contouring", "lag", "terminal_contouring", "terminal_lag", "progress", "progress_acceleration",
                     "slack_weight", "reproject_window"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ConfigError(f"PathFollowingOptions.{name} = {v!r}; accepted: finite >= 0")
        bq = self.backup_qpsol
        if bq is not None and not (isinstance(bq, str) and ca.has_conic(bq)):
            raise ConfigError(f"PathFollowingOptions.backup_qpsol = {self.backup_qpsol!r}; accepted: None or an "
                              "available casadi.conic plugin, e.g. 'proxqp', 'osqp', 'daqp'")
        if self.s0 is not None and not math.isfinite(self.s0):
            raise ConfigError(f"PathFollowingOptions.s0 = {self.s0!r}; accepted: finite or None")
        if self.search_span is not None and not (self.search_span > 0 and math.isfinite(self.search_span)):
            raise ConfigError(f"PathFollowingOptions.search_span = {self.search_span!r}; accepted: finite > 0 or None")


class NMPCPathFollowing:
    """NMPC path following with contouring and lag errors and a progress reward (a `Controller`).

    Parameters
    ----------
    model : Model
        Prediction model, `singletrack.models.motorcycle` (smooth tires, e.g. ``"coupled_smooth"``).
    path : object
        C^2 (or smoother) path with ``evaluate(s, order)`` -> ``(order+1, 2)`` (or ``(order+1, n, 2)``
        for a vector ``s``), e.g. ``singletrack.ocp.paths.agile_eight_2_67()`` whose parameter is
        the tau of (2.67).
    options : NMPCOptions, optional
        Horizon, dt, solver, limits and the weights shared with `NMPCTracking` (module docstring).
        Use OSQP (the default): qrqp returns "success" on QPs it did not solve (`_rti_step`).
    path_options : PathFollowingOptions, optional
    p : array_like, optional
        Prediction-model parameters.

    Attributes
    ----------
    problem : MultipleShootingProblem
        On the augmented state ``(x, s, v_s)`` (nx + 2) and control ``(u, a_s, eps_slip, eps_roll)``
        (nu + 3), the slacks of the soft lateral-slip and roll constraints.
    failures : int
        Failed steps so far (fallbacks).
    s, v_s : float
        Path parameter and its rate at the last step.
    """

    def __init__(self, model: Model, path, options: NMPCOptions | None = None,
                 path_options: PathFollowingOptions | None = None, p=None) -> None:
        motorcycle_info(model, "NMPCPathFollowing")
        require_continuity(path, 2, "NMPCPathFollowing")
        if options is not None and not isinstance(options, NMPCOptions):
            raise ConfigError(f"NMPCPathFollowing.options of type {type(options).__name__}; accepted: NMPCOptions")
        if path_options is not None and not isinstance(path_options, PathFollowingOptions):
            raise ConfigError(f"NMPCPathFollowing.path_options of type {type(path_options).__name__}; "
                              "accepted: PathFollowingOptions")
        self.model, self.path = model, path
        self.options = options or NMPCOptions()
        self.path_options = po = path_options or PathFollowingOptions()
        if po.s0 is None and po.search_span is None and getattr(path, "period", None) is None:
            raise ConfigError("NMPCPathFollowing: the path has no period; give PathFollowingOptions.s0 or search_span")
        self.p = np.asarray(model.p_default if p is None else p, dtype=float)
        self._ix = {n: i for i, n in enumerate(model.state_names)}
        self._g = float(self.p[model.p.index("g")])  # m/s^2
        self.nx, self.nu = model.nx, model.nu
        self.problem = self._build_problem()
        self._backup_qp = None
        if self.options.mode == "rti" and po.backup_qpsol is not None:
            qd = self.problem.qp_data
            self._backup_qp = ca.conic("nmpc_path_qp_backup", po.backup_qpsol,
                                       {"h": qd.sparsity_out(0), "a": qd.sparsity_out(2)},
                                       _BACKUP_QP_OPTIONS.get(po.backup_qpsol, {"error_on_fail": False}))
        self._w = None
        self._u_prev = np.zeros(self.nu)
        self.failures = 0
        self._fail_run = 0
        self.s, self.v_s = float("nan"), float("nan")

    # ------------------------------------------------------------------ problem
    def _dynamics(self) -> ca.Function:
        o, m = self.options, self.model
        scheme = build_interval(TranscriptionOptions(method="multiple-shooting", integrator="rk4",
                                                     substeps=o.substeps), m.f, None, np.ones(m.nx))
        x, u = ca.SX.sym("x", m.nx), ca.SX.sym("u", m.nu)
        s, v, a = ca.SX.sym("s"), ca.SX.sym("v_s"), ca.SX.sym("a_s")
        eps = ca.SX.sym("eps", 2)
        xn = scheme.step(x, u, ca.SX(0, 1), o.dt, ca.DM(self.p))[0]
        dt = o.dt
        # exact integration of the double integrator s'' = a_s (a_s held over the interval); the slack
        # slacks eps of the soft slip and roll constraints do not enter the dynamics
        return ca.Function("F_path", [ca.vertcat(x, s, v), ca.vertcat(u, a, eps)],
                           [ca.vertcat(xn, s + dt * v + 0.5 * dt**2 * a, v + dt * a)])

    def _dynamics_jacobian(self) -> ca.Function:
        """`_dynamics` with its Jacobians, ``(x_aug, u_aug) -> (x_next, A, B)``, by RK4 forward sensitivities.

        RK4 on the augmented ODE ``(f(x, u), v_s, a_s)`` is the map of `_dynamics`: RK4 is exact for
        the double integrator ``s'' = a_s`` with ``a_s`` held (its solution is quadratic in t), so the
        two agree to rounding (``tests/test_nmpc_path.py``).  This is the small stage function that
        `MultipleShootingProblem` maps over the horizon and compiles to C.
        """
        o, m = self.options, self.model
        nx, nu = m.nx, m.nu
        x, u, p = ca.SX.sym("x", nx + 2), ca.SX.sym("u", nu + 3), ca.SX.sym("p", len(self.p))
        f_aug = ca.Function("f_path_aug", [x, u, p], [ca.vertcat(m.f(x[:nx], u[:nu], p), x[nx + 1], u[nu])])
        return rk4_sensitivities(f_aug, self.p, o.dt, o.substeps, name="nmpc_path_rk4_sens")

    def _bounds(self):
        m, ix, lim, po = self.model, self._ix, self.options.limits, self.path_options
        lo, hi = m.x.lower.copy(), m.x.upper.copy()
        lo[ix["sigma"]], hi[ix["sigma"]] = -lim.sigma_max, lim.sigma_max
        soft = po.slack_weight > 0
        if not soft:  # hard roll bound on nodes 1..N (else soft, in _path_constraints)
            lo[ix["phi_b"]], hi[ix["phi_b"]] = -lim.roll_max, lim.roll_max
        lbx = np.concatenate([lo, [-np.inf, 0.0]])
        ubx = np.concatenate([hi, [np.inf, po.progress_rate_max]])
        slack_hi = np.inf if soft else 0.0  # weight 0: hard constraints, slacks fixed at 0
        lbu = np.concatenate([lim.u_lower, [-po.progress_acceleration_max, 0.0, 0.0]])
        ubu = np.concatenate([lim.u_upper, [po.progress_acceleration_max, slack_hi, slack_hi]])
        return lbx, ubx, lbu, ubu

    def _path_constraints(self, k, xk, uk):
        o, inf = self.options, np.inf
        if k == 0:
            return None  # node 0 is the measurement: constraining it could make the QP infeasible
        out = self.model.output_function(x=xk[: self.nx], u=uk[: self.nu], p=ca.DM(self.p))
        g, lb, ub = [], [], []
        if self.path_options.slack_weight > 0:  # soft roll bound |phi_b| <= roll_max + eps_roll
            phi, eps_r, rm = xk[self._ix["phi_b"]], uk[self.nu + 2], o.limits.roll_max
            g += [phi - eps_r, phi + eps_r]
            lb += [-inf, -rm]
            ub += [rm, inf]
        if o.slip_constraints and math.isfinite(o.limits.lateral_slip_max):
            s, eps = o.limits.lateral_slip_max, uk[self.nu + 1]
            # soft: |lambda| <= s + eps with eps >= 0 penalized (PathFollowingOptions.slack_weight)
            g += [out["lambda_feq"] - eps, out["lambda_feq"] + eps, out["lambda_req"] - eps, out["lambda_req"] + eps]
            lb += [-inf, -s, -inf, -s]
            ub += [s, inf, s, inf]
        if o.load_constraints:
            g += [out["F_fz"], out["F_rz"]]
            lb += [0.0, 0.0]
            ub += [np.inf, np.inf]
        return (ca.vertcat(*g), lb, ub) if g else None

    def _node_terms(self, x, par):
        """Contouring, lag, heading error, path speed and roll target of node state ``x`` (SX)."""
        ix, nx = self._ix, self.nx
        s, v = x[nx], x[nx + 1]
        s_bar, P, dP, ddP, psi_bar = par[0], par[1:3], par[3:5], par[5:7], par[7]
        delta = s - s_bar
        e_con, e_lag = contouring_lag_errors(x[ix["X"]], x[ix["Y"]], P, dP, ddP, delta)
        speed2 = dP[0] ** 2 + dP[1] ** 2
        cross = dP[0] * ddP[1] - dP[1] * ddP[0]
        e_psi = x[ix["psi"]] - (psi_bar + delta * cross / speed2)
        tx, ty = dP[0] + ddP[0] * delta, dP[1] + ddP[1] * delta
        v_path = v * ca.sqrt(tx**2 + ty**2)  # m/s
        # normal acceleration kappa v_path^2 with kappa = cross/|P'|^3 (curvature at s_bar, 1/m)
        roll_ref = ca.atan(cross / speed2**1.5 * v_path**2 / self._g)
        return e_con, e_lag, e_psi, v_path, roll_ref

    def _residuals(self, X, U, q):
        o, ix, wt, po, nu, N, nx = (self.options, self._ix, self.options.weights, self.path_options, self.nu,
                                    self.options.horizon, self.nx)
        par = ca.reshape(q[: NPAR * (N + 1)], NPAR, N + 1)
        u_prev = q[NPAR * (N + 1):]
        Wu, Wdu = np.sqrt(np.array(wt.inputs)), np.sqrt(np.array(wt.input_rates))
        sq = math.sqrt(o.dt)  # stage terms integrate over dt
        r = math.sqrt
        res = []
        for k in range(N):
            x, u = X[k], U[k]
            e_con, e_lag, e_psi, v_path, roll_ref = self._node_terms(x, par[:, k])
            du = u[:nu] - (u_prev if k == 0 else U[k - 1][:nu])
            res += [sq * r(po.contouring) * e_con, sq * r(po.lag) * e_lag,
                    sq * r(po.progress) * (x[nx + 1] - po.progress_rate),
                    sq * r(po.progress_acceleration) * u[nu], sq * r(po.slack_weight) * u[nu + 1:nu + 3],
                    sq * r(wt.speed) * (x[ix["v_rx"]] - v_path),
                    sq * r(wt.heading) * e_psi,
                    sq * r(wt.roll) * (x[ix["phi_b"]] - roll_ref),
                    sq * r(wt.roll_rate) * x[ix["dphi_b"]],
                    sq * Wu * u[:nu], sq * Wdu * du]
        x = X[N]
        e_con, e_lag, e_psi, v_path, roll_ref = self._node_terms(x, par[:, N])
        res += [r(po.terminal_contouring) * e_con, r(po.terminal_lag) * e_lag,
                r(wt.terminal_heading) * e_psi,
                r(wt.terminal_roll) * (x[ix["phi_b"]] - roll_ref),
                r(wt.terminal_roll_rate) * x[ix["dphi_b"]]]
        return ca.vertcat(*res)

    def _build_problem(self) -> MultipleShootingProblem:
        o = self.options
        lbx, ubx, lbu, ubu = self._bounds()
        nq = NPAR * (o.horizon + 1) + self.nu
        return MultipleShootingProblem(
            self._dynamics(), self.nx + 2, self.nu + 3, o.horizon, nq, self._residuals, self._path_constraints,
            lbx, ubx, lbu, ubu, mode=o.mode, solver=o.solver, qpsol=o.qpsol, max_iter=o.max_iter,
            regularization=o.regularization, qp_tolerance=o.qp_tolerance, max_cpu_time=o.max_cpu_time,
            hessian=o.resolved_hessian, qp_data=o.qp_data, codegen=o.codegen,
            stage_jacobian=self._dynamics_jacobian() if o.mode == "rti" and o.qp_data == "structured" else None)

    # ------------------------------------------------------------------ path data
    def _path_parameters(self, s_nodes: np.ndarray, psi: float) -> np.ndarray:
        """Per-node expansion data, shape ``(NPAR, N+1)``; heading unwrapped to the branch nearest ``psi``."""
        d = np.asarray(self.path.evaluate(np.asarray(s_nodes, dtype=float), 2), dtype=float)  # (3, N+1, 2)
        heading = np.unwrap(np.arctan2(d[1, :, 1], d[1, :, 0]))
        heading += 2 * np.pi * np.round((psi - heading[0]) / (2 * np.pi))
        return np.vstack([s_nodes, d[0, :, 0], d[0, :, 1], d[1, :, 0], d[1, :, 1], d[2, :, 0], d[2, :, 1], heading])

    def _parameters(self, w: np.ndarray, x_aug: np.ndarray) -> np.ndarray:
        Xs, _ = self.problem.split(w)
        par = self._path_parameters(Xs[:, self.nx], float(x_aug[self._ix["psi"]]))
        return np.concatenate([x_aug, par.ravel(order="F"), self._u_prev])

    def _guess(self, s0: float, v0: float, x: np.ndarray) -> np.ndarray:
        """A plan along the path from ``s0`` at constant ``v0``: position, heading, roll and speed from the path."""
        o, ix, nx = self.options, self._ix, self.nx
        s_nodes = s0 + v0 * o.dt * np.arange(o.horizon + 1)
        par = self._path_parameters(s_nodes, float(x[ix["psi"]]))
        dP, ddP = par[3:5], par[5:7]
        sp = np.hypot(dP[0], dP[1])
        kappa = (dP[0] * ddP[1] - dP[1] * ddP[0]) / sp**3
        v_path = v0 * sp
        Xs = np.tile(np.concatenate([x, [s0, v0]]), (o.horizon + 1, 1))
        Xs[:, ix["X"]], Xs[:, ix["Y"]], Xs[:, ix["psi"]] = par[1], par[2], par[7]
        Xs[:, ix["phi_b"]] = np.arctan(kappa * v_path**2 / self._g)
        Xs[:, ix["v_rx"]] = np.maximum(v_path, 0.5)
        Xs[:, nx], Xs[:, nx + 1] = s_nodes, v0
        Xs[0, :nx] = x
        Us = np.tile(np.concatenate([self._u_prev, [0.0, 0.0, 0.0]]), (o.horizon, 1))
        w = np.clip(self.problem.join(Xs, Us), self.problem.lbw, self.problem.ubw)
        w[:nx] = x
        return w

    def _initial_rate(self, s0: float, x: np.ndarray) -> float:
        """``v_s`` that matches the measured speed at ``s0``, within the bounds."""
        d = np.asarray(self.path.evaluate(s0, 1), dtype=float)
        return float(np.clip(x[self._ix["v_rx"]] / max(float(np.hypot(*d[1])), 1e-9), 0.0,
                             self.path_options.progress_rate_max))

    def _rti_step(self, w: np.ndarray, pval: np.ndarray) -> tuple[np.ndarray | None, dict]:
        """`MultipleShootingProblem.rti_step` plus a bound check of its result.

        qrqp reports "success" on QPs it did not solve and returns points outside the bounds (measured:
        2 rad past the roll bound from a measured 75 deg roll, 0.3 past the slip-ratio bounds on
        agile-eight); such a step is a failed step.
        """
        w_new, st = self._checked(self.problem.rti_step(w, pval))
        st["backup_qp"] = False
        if w_new is None and self._backup_qp is not None:
            pb, first = self.problem, st["status"]
            primary, pb.qp = pb.qp, self._backup_qp  # the same QP data through the second solver
            try:
                w_new, st = self._checked(pb.rti_step(w, pval))
            finally:
                pb.qp = primary
            st["status"] = f"{self.options.qpsol}: {first}; {self.path_options.backup_qpsol}: {st['status']}"
            st["backup_qp"] = True
        return w_new, st

    def _checked(self, result: tuple[np.ndarray | None, dict]) -> tuple[np.ndarray | None, dict]:
        pb = self.problem
        w_new, st = result
        st = dict(st)
        if w_new is not None:
            viol = float(max(np.max(pb.lbw - w_new), np.max(w_new - pb.ubw)))
            if viol > BOUND_TOLERANCE_FACTOR * self.options.qp_tolerance:
                w_new = None
                st.update(status=f"{st['status']}; step violates the bounds by {viol:.3g}", success=False)
        return w_new, st

    # ------------------------------------------------------------------ Controller protocol
    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Start at ``t0`` (s) from state ``x0``, shape (nx,): ``s`` from the projection, a converged plan."""
        x0 = np.asarray(x0, dtype=float)
        po = self.path_options
        if po.s0 is not None:
            s0 = float(po.s0)
        else:
            span = po.search_span if po.search_span is not None else float(self.path.period)
            s0 = project_on_path(self.path, x0[self._ix["X"]], x0[self._ix["Y"]], 0.0, span)
        self._u_prev = np.zeros(self.nu)
        self._u_prev[2] = -0.001  # light traction holds the speed against drag (as NMPCTracking)
        w = self._guess(s0, self._initial_rate(s0, x0), x0)
        if self.options.mode == "rti":  # converge the first plan (see NMPCTracking._converged_plan)
            for _ in range(self.options.init_iterations):
                w_new, _st = self._rti_step(w, self._parameters(w, w[: self.nx + 2]))
                if w_new is None:
                    break
                done = np.max(np.abs(w_new - w)) < 1e-8
                w = w_new
                if done:
                    break
        self._w, self._t_plan = w, float(t0)
        self.failures, self._fail_run = 0, 0
        self.s, self.v_s = s0, float(w[self.nx + 1])

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        """Control ``u`` (shape (nu,)) and info for measurement ``y`` (state vector or `Measurement`) at ``t`` (s)."""
        x = np.asarray(y, dtype=float)
        if self._w is None:
            self.reset(t, x)
        o, pb, nx, nu = self.options, self.problem, self.nx, self.nu
        delay = max(float(t) - self._t_plan, 0.0)
        w0 = pb.shift(self._w, delay, o.dt)  # warm start (and fallback plan) aligned to time t
        # The path state is carried by the plan, never measured.  The QP meets the bound v_s >= 0 only
        # to its tolerance: the max keeps the progress monotone whatever the solver's accuracy.
        s0, v0 = max(float(w0[nx]), self.s), max(float(w0[nx + 1]), 0.0)
        if self._fail_run >= o.reinit_after:  # the stale plan is no longer a useful linearization point
            s0 = project_on_path(self.path, x[self._ix["X"]], x[self._ix["Y"]], s0,
                                 s0 + self.path_options.reproject_window)
            v0 = self._initial_rate(s0, x)
            w0 = self._guess(s0, v0, x)
            self._w, self._t_plan, self._fail_run = w0, float(t), 0
        x_aug = np.concatenate([x, [s0, v0]])
        w_start = w0.copy()
        w_start[: nx + 2] = x_aug
        pval = self._parameters(w_start, x_aug)
        t_start = time.perf_counter()
        if o.mode == "rti":
            w_new, st = self._rti_step(w_start, pval)
        else:
            w_new, st = pb.solve_nlp(w_start, pval)
            st.pop("lam_g", None)
        solve_time = time.perf_counter() - t_start
        ok = w_new is not None
        if ok:
            self._w, self._t_plan, self._fail_run = w_new, float(t), 0
            u = w_new[nx + 2: nx + 2 + nu].copy()
        else:  # the previous successful plan, shifted to time t
            self.failures += 1
            self._fail_run += 1
            u = w0[nx + 2: nx + 2 + nu].copy()
        lim = o.limits
        u = np.clip(u, lim.u_lower, lim.u_upper)
        if not np.all(np.isfinite(u)):
            u = self._u_prev.copy()
        self._u_prev = u.copy()
        self.s, self.v_s = s0, v0
        d = np.asarray(self.path.evaluate(s0, 2), dtype=float)
        X, Y = float(x[self._ix["X"]]), float(x[self._ix["Y"]])
        e_con, e_lag = contouring_lag_errors(X, Y, d[0], d[1], d[2])
        info = {"solve_time": solve_time, "iterations": st["iterations"], "status": st["status"],
                "success": ok, "fallback": not ok, "failures": self.failures, "backup_qp": bool(st.get("backup_qp")),
                "cost": st["cost"] if ok else float("nan"),
                "tau": s0, "tau_dot": v0, "X_ref": float(d[0, 0]), "Y_ref": float(d[0, 1]),
                "position_error": float(math.hypot(X - d[0, 0], Y - d[0, 1])),
                "contouring_error": float(e_con), "lag_error": float(e_lag)}
        return u, info

    def plan(self) -> tuple[np.ndarray, np.ndarray]:
        """The current plan: augmented states ``(N+1, nx+2)`` (last two: s, v_s) and controls ``(N, nu+1)``."""
        if self._w is None:
            raise ConfigError("NMPCPathFollowing.plan: call reset() or step() first")
        return self.problem.split(self._w)
