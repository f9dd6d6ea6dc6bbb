"""Nonlinear MPC path following (model-predictive contouring control) of the Ch.2 motorcycle, a `Controller`.

`NMPCTracking` (`singletrack.mpc.nmpc.tracking`) tracks a reference in *time*: on the agile "8" (2.67) with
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

Solvers, warm start, fallback and clipping are the `RecedingHorizonController` loop that
`NMPCTracking` runs too.  The controller is an instance of the general builder
(`singletrack.mpc.nmpc.builder.NMPC`): `path_model` is the prediction model with the controller
states ``(s, v_s)`` and controls ``(a_s, eps_slip, eps_roll)``, `path_problem` the cost and
constraints above by name (the path's expansion data are node parameters); this class lays plans
along the path, carries ``s``, and adds a bound check of each RTI step and a second QP solver
(`_rti_step`).
``NMPCOptions.weights.position``/``terminal_position`` are not used (the contouring and lag weights
of `PathFollowingOptions` replace them); the other weights are.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from singletrack._validate import instance_of
from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import motorcycle_info
from singletrack.models.core import Model
from singletrack.mpc.nmpc.builder import NMPC
from singletrack.mpc.nmpc.motorcycle import MotorcycleParts
from singletrack.mpc.nmpc.options import NMPCOptions, PathFollowingOptions
from singletrack.mpc.nmpc.problem import NMPCProblem
from singletrack.ocp.paths import require_continuity

__all__ = ["NMPCPathFollowing", "contouring_lag_errors", "project_on_path", "path_model", "path_problem", "NPAR",
           "BOUND_TOLERANCE_FACTOR"]

NPAR = 8  # per-node path parameters: s_bar, X, Y, X', Y', X'', Y'', unwrapped heading

#: A QP step whose result leaves the variable bounds by more than this many times
#: `NMPCOptions.qp_tolerance` (in the variables' units: rad, m/s, 1) is a failed step.  OSQP meets
#: bounds to about its eps (1e-4 by default, 3e-5 seen); qrqp returned "success" with steps 0.3 past
#: the slip-ratio bounds and 2 rad past the roll bound (an infeasible QP), which this catches.
BOUND_TOLERANCE_FACTOR = 10.0

def _backup_qp_options(plugin: str, max_iter: int) -> dict:
    """`casadi.conic` options of the second QP solver; ``max_iter`` caps proxqp's outer iterations,
    which bounds its time (`PathFollowingOptions.backup_max_iter`; OSQP keeps 20000 iterations of
    ~20 us, qrqp its own cap)."""
    if plugin == "proxqp":
        return {"proxqp": {"max_iter": int(max_iter), "eps_abs": 1e-7, "backend": "sparse"}, "error_on_fail": False}
    if plugin == "osqp":
        return {"osqp": {"verbose": False, "max_iter": 20000, "polish": True}, "error_on_fail": False}
    if plugin == "qrqp":
        return {"print_iter": False, "print_header": False, "error_on_fail": False}
    return {"error_on_fail": False}


#: The second solver's options at the default cap (also used by `singletrack.mpc.nmpc.multistage`).
_BACKUP_QP_OPTIONS = {k: _backup_qp_options(k, PathFollowingOptions.backup_max_iter)
                      for k in ("proxqp", "osqp", "qrqp")}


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




def path_model(model: Model) -> Model:
    """The prediction model of path following: ``model`` with the states ``s, v_s`` and the controls
    ``a_s, eps_slip, eps_roll`` (``s' = v_s``, ``v_s' = a_s``; the slacks do not enter), and its outputs."""
    nx, nu = model.nx, model.nu
    x, u, p = ca.SX.sym("x", nx + 2), ca.SX.sym("u", nu + 3), ca.SX.sym("p", model.n_p)
    xdot = ca.vertcat(model.f(x[:nx], u[:nu], p), x[nx + 1], u[nu])
    out = model.output_function(x=x[:nx], u=u[:nu], p=p) if model.output_function is not None else {}
    inf = [math.inf, math.inf]
    return Model.from_casadi(
        f"{model.name}_path", x, u, xdot, p, state_names=[*model.state_names, "s", "v_s"],
        control_names=[*model.control_names, "a_s", "eps_slip", "eps_roll"],
        parameter_names=list(model.parameter_names), p_default=model.p_default,
        state_units=[*model.x.units, "1", "1/s"], control_units=[*model.u.units, "1/s^2", "1", "rad"],
        parameter_units=list(model.p.units),
        state_bounds=([*model.x.lower, -math.inf, -math.inf], [*model.x.upper, *inf]),
        control_bounds=([*model.u.lower, -math.inf, -math.inf, -math.inf], [*model.u.upper, *inf, math.inf]),
        outputs={k: (out[k], model.output_units[k]) for k in model.output_units})


def _node_terms(v):
    """Contouring, lag, heading error, path speed and roll target at a node (`Variables` ``v``; SX).

    ``v["path"]`` is the node's expansion data (`NPAR` rows: s_bar, P, P', P'', unwrapped heading).
    """
    par = v["path"]
    s_bar, P, dP, ddP, psi_bar = par[0], par[1:3], par[3:5], par[5:7], par[7]
    delta = v["s"] - s_bar
    e_con, e_lag = contouring_lag_errors(v["X"], v["Y"], P, dP, ddP, delta)
    speed2 = dP[0] ** 2 + dP[1] ** 2
    cross = dP[0] * ddP[1] - dP[1] * ddP[0]
    e_psi = v["psi"] - (psi_bar + delta * cross / speed2)
    tx, ty = dP[0] + ddP[0] * delta, dP[1] + ddP[1] * delta
    v_path = v["v_s"] * ca.sqrt(tx**2 + ty**2)  # m/s
    # normal acceleration kappa v_path^2 with kappa = cross/|P'|^3 (curvature at s_bar, 1/m)
    roll_ref = ca.atan(cross / speed2**1.5 * v_path**2 / v["g"])
    return e_con, e_lag, e_psi, v_path, roll_ref


def path_problem(model: Model, options: NMPCOptions, path_options: PathFollowingOptions) -> NMPCProblem:
    """The contouring cost and the (soft) constraints of the module docstring as an `NMPCProblem` on `path_model`.

    The term and row order is the first implementation's (the same Gauss-Newton QP).  The stage term
    ``v_s`` has the reference `PathFollowingOptions.progress_rate`, set by `NMPCPathFollowing`.
    """
    wt, lim, po, controls = options.weights, options.limits, path_options, model.control_names
    act, inf = lim.actuators, math.inf
    soft = po.slack_weight > 0

    def term(i):
        return lambda v: _node_terms(v)[i]

    residuals = {"contouring": term(0), "lag": term(1), "heading_error": term(2),
                 "speed_error": lambda v: v["v_rx"] - _node_terms(v)[3],
                 "roll_error": lambda v: v["phi_b"] - _node_terms(v)[4]}
    stage = {"contouring": po.contouring, "lag": po.lag, "v_s": po.progress, "a_s": po.progress_acceleration,
             "eps_slip": po.slack_weight, "eps_roll": po.slack_weight, "speed_error": wt.speed,
             "heading_error": wt.heading, "roll_error": wt.roll, "dphi_b": wt.roll_rate,
             **dict(zip(controls, wt.inputs))}
    terminal = {"contouring": po.terminal_contouring, "lag": po.terminal_lag, "heading_error": wt.terminal_heading,
                "roll_error": wt.terminal_roll, "dphi_b": wt.terminal_roll_rate}
    slack_hi = inf if soft else 0.0  # weight 0: hard constraints, slacks fixed at 0
    bounds = {"sigma": (-lim.sigma_max, lim.sigma_max), "v_s": (0.0, po.progress_rate_max),
              **{n: (lo, hi) for n, lo, hi in zip(controls, act.lower(controls), act.upper(controls))},
              "a_s": (-po.progress_acceleration_max, po.progress_acceleration_max),
              "eps_slip": (0.0, slack_hi), "eps_roll": (0.0, slack_hi)}
    constraints = {}
    rm, sl = lim.roll_max, lim.lateral_slip_max
    if soft:  # |phi_b| <= roll_max + eps_roll (else a state bound)
        constraints["roll"] = (lambda v: ca.vertcat(v["phi_b"] - v["eps_roll"], v["phi_b"] + v["eps_roll"]),
                               [-inf, -rm], [rm, inf])
    else:
        bounds["phi_b"] = (-rm, rm)
    if options.slip_constraints and math.isfinite(sl):  # |lambda| <= lateral_slip_max + eps_slip
        constraints["slip"] = (lambda v: ca.vertcat(v["lambda_feq"] - v["eps_slip"], v["lambda_feq"] + v["eps_slip"],
                                                    v["lambda_req"] - v["eps_slip"], v["lambda_req"] + v["eps_slip"]),
                               [-inf, -sl, -inf, -sl], [sl, inf, sl, inf])
    if options.load_constraints:
        constraints["loads"] = (lambda v: ca.vertcat(v["F_fz"], v["F_rz"]), [0.0, 0.0], [inf, inf])
    return NMPCProblem(stage=stage, terminal=terminal, input_rates=dict(zip(controls, wt.input_rates)),
                       bounds=bounds, residuals=residuals, constraints=constraints, node_parameters={"path": NPAR})


class NMPCPathFollowing(MotorcycleParts, NMPC):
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
        (nu + 3), the slacks of the soft lateral-slip and roll constraints (`path_model`).
    failures : int
        Failed steps so far (fallbacks).
    s, v_s : float
        Path parameter and its rate at the last step.
    """

    def __init__(self, model: Model, path, options: NMPCOptions | None = None,
                 path_options: PathFollowingOptions | None = None, p=None) -> None:
        require_continuity(path, 2, "NMPCPathFollowing")
        motorcycle_info(model, "NMPCPathFollowing")
        if options is not None:
            instance_of("NMPCPathFollowing.options", options, NMPCOptions)
        if path_options is not None:
            instance_of("NMPCPathFollowing.path_options", path_options, PathFollowingOptions)
        self.path = path
        self.path_options = po = path_options or PathFollowingOptions()
        if po.s0 is None and po.search_span is None and getattr(path, "period", None) is None:
            raise ConfigError("NMPCPathFollowing: the path has no period; give PathFollowingOptions.s0 or search_span")
        options = options or NMPCOptions()
        super().__init__(model, path_problem(model, options, po), options, p, prediction=path_model(model),
                         fixed_parameters=True)
        self.set_reference(v_s=po.progress_rate)
        self._path_rows = self.spec.node_rows["path"]
        self._backup_qp = None
        if self.options.mode == "rti" and po.backup_qpsol is not None:
            qd = self.problem.qp_data
            self._backup_qp = ca.conic("nmpc_path_qp_backup", po.backup_qpsol,
                                       {"h": qd.sparsity_out(0), "a": qd.sparsity_out(2)},
                                       _backup_qp_options(po.backup_qpsol, po.backup_max_iter))
        self.s, self.v_s = float("nan"), float("nan")

    def _dynamics(self) -> ca.Function:
        """``F(x_aug, u_aug)``: RK4 of the model and the exact double integrator ``s'' = a_s`` (a_s held)."""
        o, nx, nu = self.options, self.nx, self.nu
        x, u = ca.SX.sym("x", nx + 2), ca.SX.sym("u", nu + 3)
        xn = self._model_interval(x[:nx], u[:nu])
        dt, s, v, a = o.dt, x[nx], x[nx + 1], u[nu]
        # the slacks eps of the soft slip and roll constraints do not enter the dynamics
        return ca.Function("F_path", [x, u], [ca.vertcat(xn, s + dt * v + 0.5 * dt**2 * a, v + dt * a)])

    # ------------------------------------------------------------------ path data
    def _path_parameters(self, s_nodes: np.ndarray, psi: float) -> np.ndarray:
        """Per-node expansion data, shape ``(NPAR, N+1)``; heading unwrapped to the branch nearest ``psi``."""
        d = np.asarray(self.path.evaluate(np.asarray(s_nodes, dtype=float), 2), dtype=float)  # (3, N+1, 2)
        heading = np.unwrap(np.arctan2(d[1, :, 1], d[1, :, 0]))
        heading += 2 * np.pi * np.round((psi - heading[0]) / (2 * np.pi))
        return np.vstack([s_nodes, d[0, :, 0], d[0, :, 1], d[1, :, 0], d[1, :, 1], d[2, :, 0], d[2, :, 1], heading])

    def _parameters(self, w: np.ndarray, x_aug: np.ndarray) -> np.ndarray:
        """The problem's parameters for plan ``w`` (expanded around its path states) and node 0 ``x_aug``."""
        Xs, _ = self.problem.split(w)
        self._ref[self._path_rows, :] = self._path_parameters(Xs[:, self.nx], float(x_aug[self._ix["psi"]]))
        return self._pack(x_aug, self._ref)

    def _problem_parameters(self, t, x, w):
        return self._parameters(w, w[: self.nx + 2])

    def _guess(self, s0: float, v0: float, x: np.ndarray) -> np.ndarray:
        """A plan along the path from ``s0`` at constant ``v0``: position, heading, roll and speed from the path."""
        o, nx = self.options, self.nx
        s_nodes = s0 + v0 * o.dt * np.arange(o.horizon + 1)
        par = self._path_parameters(s_nodes, float(x[self._ix["psi"]]))
        dP, ddP = par[3:5], par[5:7]
        sp = np.hypot(dP[0], dP[1])
        kappa = (dP[0] * ddP[1] - dP[1] * ddP[0]) / sp**3
        v_path = v0 * sp
        Xs = self._states_along(x, par[1], par[2], par[7], np.arctan(kappa * v_path**2 / self._g), v_path,
                                tail=[s0, v0])
        Xs[:, nx], Xs[:, nx + 1] = s_nodes, v0
        Us = np.tile(np.concatenate([self._u_prev, [0.0, 0.0, 0.0]]), (o.horizon, 1))
        return self._plan_from(Xs, Us, x)

    def _initial_rate(self, s0: float, x: np.ndarray) -> float:
        """``v_s`` that matches the measured speed at ``s0``, within the bounds."""
        d = np.asarray(self.path.evaluate(s0, 1), dtype=float)
        return float(np.clip(x[self._ix["v_rx"]] / max(float(np.hypot(*d[1])), 1e-9), 0.0,
                             self.path_options.progress_rate_max))

    def _path_state(self, w0: np.ndarray) -> tuple[float, float]:
        """``(s, v_s)`` of node 0 of the shifted plan ``w0``.

        The path state is carried by the plan, never measured.  The QP meets the bound v_s >= 0 only
        to its tolerance: the max keeps the progress monotone whatever the solver's accuracy.
        """
        return max(float(w0[self.nx]), self.s), max(float(w0[self.nx + 1]), 0.0)

    def _fresh_plan(self, t, x, stale=None):
        """A plan along the path from ``s``: at `reset` the projection of ``x`` on the path over
        ``[0, search_span]`` (or `PathFollowingOptions.s0`); after failures the projection within
        `PathFollowingOptions.reproject_window` ahead of the stale plan's ``s``."""
        po, ix = self.path_options, self._ix
        if stale is not None:
            s_old = self._path_state(stale)[0]
            s0 = project_on_path(self.path, x[ix["X"]], x[ix["Y"]], s_old, s_old + po.reproject_window)
        elif po.s0 is not None:
            s0 = float(po.s0)
        else:
            span = po.search_span if po.search_span is not None else float(self.path.period)
            s0 = project_on_path(self.path, x[ix["X"]], x[ix["Y"]], 0.0, span)
        self.s = s0
        return self._guess(s0, self._initial_rate(s0, x), x)

    def _node0(self, x, w0):
        return np.concatenate([x, self._path_state(w0)])

    # ------------------------------------------------------------------ the RTI step
    def _rti_step(self, w: np.ndarray, pval: np.ndarray) -> tuple[np.ndarray | None, dict]:
        """`MultipleShootingProblem.rti_step` plus a bound check of its result and the second QP solver.

        qrqp reports "success" on QPs it did not solve and returns points outside the bounds (measured:
        2 rad past the roll bound from a measured 75 deg roll, 0.3 past the slip-ratio bounds on
        agile-eight); such a step is a failed step.  A failed step is re-solved by
        `PathFollowingOptions.backup_qpsol` (same QP data) before it counts as a failure.
        """
        pb = self.problem
        w_new, st = self._checked(pb.rti_step(w, pval))
        st["backup_qp"] = False
        if w_new is None and self._backup_qp is not None:
            first = st["status"]
            c0 = time.process_time()
            w_new, st = self._checked(pb.rti_step(w, pval, qp=self._backup_qp))
            st["status"] = f"{self.options.qpsol}: {first}; {self.path_options.backup_qpsol}: {st['status']}"
            st["backup_qp"] = True
            st["backup_qp_cpu"] = time.process_time() - c0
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
        super().reset(t0, x0)
        self.v_s = float(self._w[self.nx + 1])

    def _finish_step(self, t, x, node0, stats):
        self.s, self.v_s = float(node0[self.nx]), float(node0[self.nx + 1])
        d = np.asarray(self.path.evaluate(self.s, 2), dtype=float)
        X, Y = float(x[self._ix["X"]]), float(x[self._ix["Y"]])
        e_con, e_lag = contouring_lag_errors(X, Y, d[0], d[1], d[2])
        return {"backup_qp": bool(stats.get("backup_qp")), "tau": self.s, "tau_dot": self.v_s,
                **self._reference_info(x, d[0, 0], d[0, 1]),
                "contouring_error": float(e_con), "lag_error": float(e_lag)}
