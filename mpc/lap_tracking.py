"""Tracking the minimum-time lap: an NMPC that follows an OCP's optimal lap in time, with feed-forward.

The spatial minimum-time lap OCP (`singletrack.ocp.maneuvers`, ``agile-eight-laptime``: 7.730 s on
the +-1.5 m corridor about (2.67)) gives states ``x*(t)`` and piecewise-constant inputs ``u*(t)``
of the smooth-tire motorcycle.  `OCPLapReference` holds them as functions of time (a flying lap:
periodic, so ``t`` beyond the lap wraps around); `LapTrackingNMPC` is an instance of the general
builder (`singletrack.mpc.nmpc.builder.NMPC`) whose cost is, per node k of the horizon,

    sum_i w_i (x_i,k - x*_i(t + k dt))^2 + sum_j w_u,j (u_j,k - u*_j(t + k dt))^2
    + sum_j w_du,j (u_j,k - u_j,k-1)^2,

with the references set at every step over the horizon (`NMPC.set_reference`).  The input term is
the feed-forward: on the optimum (no error) the QP's minimizer is ``u = u*``, the OCP's inputs; a
deviation ``u - u*`` is paid for at ``w_u``.  Tracking in *time* (not in the path parameter) is the
right choice here: the reference is dynamically feasible at its own timing (the OCP solved exactly
this model), so the timing-induced infeasibility of `NMPCTracking` on the nominal (2.67) traversal
(issue 5: 63 deg of roll needed) does not arise, and the lap time is the OCP's if the tracking holds.

Weights (Bryson's rule, ``w = 1 / (acceptable deviation)^2``, per second of the horizon)
-----------------------------------------------------------------------------------------
* position X, Y: 0.2 m (the corridor is +-1.5 m and the OCP rides its edge at the apexes: a
  0.2 m error keeps 87% of the margin), ``w = 25``;
* heading psi: 0.05 rad (0.05 rad over the 1.5 s the errors take to die out at 10 m/s is 0.75 m of
  lateral drift), ``w = 400``;
* roll phi_b: 0.05 rad (3 deg; the optimum rides 55 deg of lean and the load limits: a few degrees
  more lifts a wheel), ``w = 400``; roll rate 0.5 rad/s, ``w = 4``;
* speeds v_rx, v_ry: 0.3 m/s (3% of the lap's mean speed; the lap time follows v_rx), ``w = 11``;
* steer sigma: 0.02 (the steering function's units; the optimum's range is +-0.1), ``w = 2500``;
* inputs about the feed-forward: omega_sigma 0.3 1/s (a third of the rate bound), ``w = 11``;
  slip ratios 0.02 (a fifth of their range), ``w = 2500``;
* input rates: the comparison's NMPC weights (`DEFAULT_INPUT_RATE_WEIGHTS`), against chatter on
  the noisy measurement;
* terminal: the state weights times `TERMINAL_FACTOR` = 1 s (the cost-to-go of about one second
  of the same errors; no terminal set).

These are fixed before any closed-loop run; bench/lap_tracking.py records what was tried.

Which lap to track (measured; docs/reproduction.md, "Beyond the dissertation: tracking the
minimum-time lap")
-----------------------------------------------------------------------------------------
The optimum itself (7.730 s) rides a normal load of 0, 55 deg of lean and the slip limits.  On
the exact-tire plant a wheel lifts there even without noise (loads 197 N below the smooth-tire
prediction at 5.18 s, with 1-2 cm of tracking error); with the soft load bounds
``F_z >= 250 N`` (`lap_tracking_problem`'s ``load_margin``: that deficit rounded up) it completes
one noise seed of three.  Tracking the lap re-solved with tightened bounds (corridor 1.4 m, roll
52 deg, slips at 0.85 of their peaks: 7.996 s) with the load bounds completes 8 of 8 seeds at
7.988-7.998 s, inside the 1.5 m corridor, without wheel lift.  The optional corridor bound
(`corridor_model`, ``corridor``) kept the distance inside but did not prevent the fall.

On the eight (2.66) the lap accelerates out of its curves at the wheelie limit (front load 2-35 N
over long arcs of the optimum and of the tightened lap); a closed loop on the noisy plant tracking
it lifts the front wheel (3.30 s on the optimum, 11.06 s on the tightened lap), whatever its own
load bound, because the reference violates that bound.  The lap re-solved with loads >= 250 N
(`build_maneuver`'s ``load_margin``: the NMPC's own bound, so the reference respects the headroom
the closed loop keeps) and the corridor 1.4 m (0.1 m for the lateral error: 0.034 m measured beyond
a 1.5 m lap's edge with the margin alone) laps in 15.182 s; tracking it still lifted the front
wheel on one seed of three (seed 2, 10.96 s, -74 N with 2.5 cm of tracking error): the applied
input's load was unbounded (`_path_constraints`).  With that row: no lift.

The prediction model needs no controller states, so `NMPC`'s hooks serve as they are; this module
adds only the time-indexed reference (`_problem_parameters`) and a plan laid along the OCP lap
(`_fresh_plan`).
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np

from singletrack._validate import instance_of, positive
from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.mpc.nmpc.builder import NMPC, soft_bound_rows
from singletrack.mpc.nmpc.options import NMPCOptions
from singletrack.mpc.nmpc.problem import NMPCProblem, Variables

__all__ = ["OCPLapReference", "LapTrackingNMPC", "lap_tracking_problem", "DEFAULT_STATE_WEIGHTS",
           "DEFAULT_INPUT_WEIGHTS", "DEFAULT_INPUT_RATE_WEIGHTS", "TERMINAL_FACTOR", "LOAD_SLACK_WEIGHT",
           "CORRIDOR_SLACK_WEIGHT", "FOOT_POINT_WEIGHT", "corridor_model"]

#: Bryson weights of the module docstring, 1/(unit)^2 per s.
DEFAULT_STATE_WEIGHTS = {"X": 25.0, "Y": 25.0, "psi": 400.0, "phi_b": 400.0, "dphi_b": 4.0,
                         "v_rx": 11.0, "v_ry": 11.0, "sigma": 2500.0}
DEFAULT_INPUT_WEIGHTS = {"omega_sigma": 11.0, "lambda_fs": 2500.0, "lambda_rs": 2500.0}
#: The comparison's NMPC input-rate weights (analysis.compare.cases.NMPC_INPUT_RATE_WEIGHTS) by name.
DEFAULT_INPUT_RATE_WEIGHTS = {"omega_sigma": 0.1, "lambda_fs": 100.0, "lambda_rs": 100.0}
#: Terminal weight = stage weight x this, s.
TERMINAL_FACTOR = 1.0
#: Slack weight of the soft normal-load bounds, 1/N^2 per s: 100 N of violation costs as much as
#: 0.2 m x 10 of position error (25 x 100 = 1 x 100^2 / 4), i.e. a load bound outranks tracking.
LOAD_SLACK_WEIGHT = 1.0
#: Slack weight of the soft corridor ``|e_n| <= w``, 1/m^2 per s: 1 cm of violation costs as much as
#: 0.63 m of position error (1e5 x 0.01^2 = 25 x 0.63^2), so the bound outranks tracking to the mm.
CORRIDOR_SLACK_WEIGHT = 1e5
#: Weight of ``e_t`` (keeps the controller's ``tau`` at the foot point, 1 cm: 1/0.01^2) and of
#: ``nu - nu*`` (the OCP's rate of tau as its feed-forward, 1/(0.1 1/s)^2), 1/(unit)^2 per s.
FOOT_POINT_WEIGHT = 1e4
NU_WEIGHT = 100.0


class OCPLapReference:
    """An OCP lap's states and inputs as functions of time (periodic: a flying lap).

    Parameters
    ----------
    t : array_like, shape (K+1,)
        Node times of the OCP, s, increasing.
    x : array_like, shape (K+1, n)
        States at the nodes (columns named ``state_names``).
    u : array_like, shape (K, m) or (K+1, m)
        Inputs, constant over ``[t_k, t_k+1)`` (named ``control_names``).
    state_names, control_names : sequence of str
    model : Model, optional
        The OCP's model (smooth tires).  If given, the states between the nodes are those of the
        model integrated from each node with that interval's input (RK4, ``dense_dt``), not a
        straight line: the nodes of a 40-interval lap are 0.19 s apart, over which the roll moves
        by up to 20 deg.
    dense_dt : float
        Sampling of the states between the nodes, s.

    Notes
    -----
    ``states(t)`` interpolates the dense samples linearly; ``t`` is taken modulo the lap time
    (every state but the position and heading is periodic in the flying lap, and those are too
    on the closed "8").
    """

    def __init__(self, t, x, u, state_names, control_names, model: Model | None = None,
                 dense_dt: float = 0.01) -> None:
        t, x, u = (np.asarray(a, dtype=float) for a in (t, x, u))
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ConfigError(f"OCPLapReference.t of shape {t.shape}; accepted: increasing times, at least 2")
        if x.shape != (t.size, len(state_names)):
            raise ConfigError(f"OCPLapReference.x of shape {x.shape}; accepted: ({t.size}, {len(state_names)})")
        if u.shape[0] == t.size:
            u = u[:-1]
        if u.shape != (t.size - 1, len(control_names)):
            raise ConfigError(f"OCPLapReference.u of shape {u.shape}; accepted: ({t.size - 1}, {len(control_names)})")
        positive("OCPLapReference.dense_dt", dense_dt)
        self.state_names, self.control_names = tuple(state_names), tuple(control_names)
        self.t_nodes, self.x_nodes, self.u_nodes = t - t[0], x, u
        self.period = float(t[-1] - t[0])
        self.t_dense, self.x_dense = self._dense(model, float(dense_dt))

    def _dense(self, model, dt):
        if model is None:
            return self.t_nodes, self.x_nodes
        idx = [model.state_names.index(n) for n in self.state_names if n in model.state_names]
        iu = [self.control_names.index(n) for n in model.control_names]
        if len(idx) != model.nx:
            raise ConfigError(f"OCPLapReference.model {model.name!r}: its states {list(model.state_names)} "
                              f"are not all in {list(self.state_names)}")
        cols = [self.state_names.index(n) for n in model.state_names]
        f = model.f
        ts, xs = [], []
        for k in range(self.t_nodes.size - 1):
            t0, t1 = self.t_nodes[k], self.t_nodes[k + 1]
            n = max(1, int(np.ceil((t1 - t0) / dt)))
            h = (t1 - t0) / n
            xk, uk = self.x_nodes[k, cols].copy(), self.u_nodes[k, iu]
            for i in range(n):
                # states the model does not have (e.g. the lap's tau): linear between the nodes
                full = self.x_nodes[k] + (i / n) * (self.x_nodes[k + 1] - self.x_nodes[k])
                full[cols] = xk
                ts.append(t0 + i * h)
                xs.append(full)
                k1 = np.asarray(f(xk, uk, model.p_default)).ravel()
                k2 = np.asarray(f(xk + h / 2 * k1, uk, model.p_default)).ravel()
                k3 = np.asarray(f(xk + h / 2 * k2, uk, model.p_default)).ravel()
                k4 = np.asarray(f(xk + h * k3, uk, model.p_default)).ravel()
                xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ts.append(self.t_nodes[-1])
        xs.append(self.x_nodes[-1])
        return np.array(ts), np.array(xs)

    def _wrap(self, times) -> np.ndarray:
        return np.mod(np.asarray(times, dtype=float), self.period)

    def states(self, times) -> np.ndarray:
        """States at ``times`` (s, from the lap's start), shape ``(len(times), n)``."""
        tt = self._wrap(np.atleast_1d(times))
        return np.column_stack([np.interp(tt, self.t_dense, self.x_dense[:, j]) for j in range(self.x_dense.shape[1])])

    def controls(self, times) -> np.ndarray:
        """Inputs at ``times`` (zero-order hold on the OCP intervals), shape ``(len(times), m)``."""
        tt = self._wrap(np.atleast_1d(times))
        k = np.clip(np.searchsorted(self.t_nodes, tt, side="right") - 1, 0, self.u_nodes.shape[0] - 1)
        return self.u_nodes[k]

    def state(self, name: str, times) -> np.ndarray:
        return self.states(times)[:, self.state_names.index(name)]

    @classmethod
    def from_result(cls, res, model: Model | None = None, dense_dt: float = 0.01) -> OCPLapReference:
        """From an `OCPResult` (``t``, ``x``, ``u``, names)."""
        return cls(res.t, res.x, res.u, res.state_names, res.control_names, model, dense_dt)


def lap_tracking_problem(model: Model, state_weights: Mapping | None = None, input_weights: Mapping | None = None,
                         input_rate_weights: Mapping | None = None, terminal_factor: float = TERMINAL_FACTOR,
                         bounds: Mapping | None = None, load_margin: float | None = None,
                         load_slack_weight: float = LOAD_SLACK_WEIGHT, corridor: float | None = None,
                         corridor_slack_weight: float = CORRIDOR_SLACK_WEIGHT) -> NMPCProblem:
    """The tracking cost of the module docstring as an `NMPCProblem` on ``model``.

    ``bounds`` (name -> (lo, hi)) are hard bounds, e.g. the actuator limits of the inputs.
    ``load_margin`` (N): soft bounds ``F_fz, F_rz >= load_margin`` on the predicted normal loads
    (outputs of the model, (2.31)) with slack weight ``load_slack_weight`` (1/N^2 per s); None: none.
    ``corridor`` (m): soft bound ``|e_n| <= corridor`` (``model`` a `corridor_model`), with the
    foot-point term ``e_t`` and the feed-forward term ``nu - nu*`` (`FOOT_POINT_WEIGHT`, `NU_WEIGHT`).
    """
    sw = dict(DEFAULT_STATE_WEIGHTS if state_weights is None else state_weights)
    uw = dict(DEFAULT_INPUT_WEIGHTS if input_weights is None else input_weights)
    rw = dict(DEFAULT_INPUT_RATE_WEIGHTS if input_rate_weights is None else input_rate_weights)
    positive("lap_tracking_problem.terminal_factor", terminal_factor)
    soft = {}
    if load_margin is not None:
        soft.update(F_fz=(float(load_margin), np.inf, load_slack_weight),
                    F_rz=(float(load_margin), np.inf, load_slack_weight))
    if corridor is not None:
        positive("lap_tracking_problem.corridor", corridor)
        soft["e_n"] = (-float(corridor), float(corridor), corridor_slack_weight)
        uw = {**uw, "e_t": FOOT_POINT_WEIGHT, "nu": NU_WEIGHT}
    return NMPCProblem(stage={**sw, **uw}, terminal={k: w * terminal_factor for k, w in sw.items()},
                       input_rates=rw, bounds=bounds, soft_bounds=soft or None)


def corridor_model(base: Model, curve: str = "agile-eight-laptime") -> Model:
    """``base`` with the lap's path parameter ``tau`` (state, ``tau' = nu``, ``nu`` a control), and the
    outputs ``e_t, e_n`` (m): the rear contact's offsets from ``P(tau)`` of the curve of ``curve``
    along its tangent and left normal (the OCP's own `foot_offsets`; ``e_n`` is the distance to the
    curve where ``e_t = 0``)."""
    from singletrack.ocp.maneuvers.models import augmented_model, foot_offsets, lissajous_reference

    md = augmented_model(base)
    x, u, p = ca.SX.sym("x", md.nx), ca.SX.sym("u", md.nu), ca.SX.sym("p", md.n_p)
    e = foot_offsets(lissajous_reference(curve), md, x)
    out = md.output_function(x=x, u=u, p=p) if md.output_function is not None else {}
    outputs = {k: (out[k], md.output_units[k]) for k in md.output_units}
    outputs.update(e_t=(e[0], "m"), e_n=(e[1], "m"))
    return Model.from_casadi(f"{base.name}_corridor", x, u, md.f(x, u, p), p, state_names=md.state_names,
                             control_names=md.control_names, parameter_names=list(md.parameter_names),
                             p_default=md.p_default, state_units=list(md.x.units), control_units=list(md.u.units),
                             parameter_units=list(md.p.units), state_bounds=(md.x.lower, md.x.upper),
                             control_bounds=(md.u.lower, md.u.upper), outputs=outputs)


class LapTrackingNMPC(NMPC):
    """NMPC tracking an OCP lap in time with its inputs as feed-forward (a `Controller`).

    Parameters
    ----------
    model : Model
        Prediction model (the OCP's motorcycle, smooth tires); its states and controls must be
        among the reference's.
    reference : OCPLapReference
    options : NMPCOptions, optional
        Horizon, dt, mode and solvers (its ``weights``/``limits`` are not read: the costs are
        `lap_tracking_problem`'s).
    problem : NMPCProblem, optional
        Default `lap_tracking_problem(model)`; its stage terms must be states and controls (they
        get the reference's values).
    t0 : float
        The time of the reference at the controller's time 0, s (the lap starts at ``t = -t0``).
    p : array_like, optional
        Prediction-model parameters.
    prediction : Model, optional
        A `corridor_model` of ``model`` for the corridor bound (its ``tau`` a controller state,
        carried by the plan; `NMPC`'s ``prediction``).
    """

    def __init__(self, model: Model, reference: OCPLapReference, options: NMPCOptions | None = None,
                 problem: NMPCProblem | None = None, t0: float = 0.0, p=None,
                 prediction: Model | None = None) -> None:
        instance_of("LapTrackingNMPC.reference", reference, OCPLapReference)
        names = prediction or model
        missing = [n for n in (*names.state_names, *names.control_names)
                   if n not in reference.state_names + reference.control_names]
        if missing:
            raise ConfigError(f"LapTrackingNMPC: the reference has no {missing}; accepted: a reference with the "
                              f"model's states and controls")
        self.reference_lap = reference
        self.t0 = float(t0)
        problem = problem or lap_tracking_problem(model)
        super().__init__(model, problem, options, p, prediction=prediction)
        pred = self.prediction
        names = [n for n in self.spec.ref_names]
        self._xcols = [(n, reference.state_names.index(n)) for n in names if n in reference.state_names]
        self._ucols = [(n, reference.control_names.index(n)) for n in names if n in reference.control_names]
        self._ix_model = [reference.state_names.index(n) for n in pred.state_names]
        self._iu_model = [reference.control_names.index(n) for n in pred.control_names[: pred.nu]]
        self._iu_applied = self._iu_model[: model.nu]

    def _node_times(self, t: float) -> np.ndarray:
        o = self.options
        return self.t0 + float(t) + o.dt * np.arange(o.horizon + 1)

    def _set_time(self, t: float) -> None:
        tt = self._node_times(t)
        xs, us = self.reference_lap.states(tt), self.reference_lap.controls(tt)
        self.set_reference({**{n: xs[:, j] for n, j in self._xcols}, **{n: us[:, j] for n, j in self._ucols}})

    def _problem_parameters(self, t, x, w):
        self._set_time(t)
        return super()._problem_parameters(t, x, w)

    def _path_constraints(self, k, xk, uk, ps=None):
        """The builder's rows on stages 1..N-1, and on stage 0 the soft bounds on outputs that depend on
        the input (the normal loads).

        The builder leaves node 0 out (its state is the measurement), but the loads (2.31) depend on
        the applied input ``u_0`` through the tire forces' accelerations: on the eight's lap at the
        wheelie limit ``dF_fz / dlambda_rs`` is about -6e4 N (seed 2 at 10.96 s: 0.006 more rear slip
        than the feed-forward took the front load from +317 N to -74 N within one 0.05 s interval),
        so without the row the one input that is applied is the one whose load is not bounded.
        """
        if k > 0:
            return super()._path_constraints(k, xk, uk, ps)
        rows = self._input_dependent_soft()
        if not rows:
            return None
        nu = self.prediction.nu
        v = Variables(self.prediction, xk, uk[:nu], self._p_symbol(ca.SX(0, 1) if ps is None else ps), "NMPC stage 0")
        g, lb, ub = [], [], []
        soft_bound_rows(v, rows, uk[nu:], g, lb, ub)
        return ca.vertcat(*g), lb, ub

    def _input_dependent_soft(self) -> list:
        """``(j, name, lo, hi)`` of the soft bounds on outputs of the prediction model that depend on its inputs."""
        if not hasattr(self, "_soft0"):
            pred = self.prediction
            out = pred.output_function
            self._soft0 = []
            if out is not None:
                x, u, p = ca.SX.sym("x", pred.nx), ca.SX.sym("u", pred.nu), ca.SX.sym("p", pred.n_p)
                o = out(x=x, u=u, p=p)
                for j, (name, lo, hi, _w) in enumerate(self.spec.soft):
                    if name in o and ca.depends_on(o[name], u):
                        self._soft0.append((j, name, lo, hi))
        return self._soft0

    def _fresh_plan(self, t, x, stale=None):
        """The OCP lap over the horizon from ``t`` (node 0 the measured state)."""
        tt = self._node_times(t)
        Xs = self.reference_lap.states(tt)[:, self._ix_model]
        Us = self.reference_lap.controls(tt[:-1])[:, self._iu_model]
        Us = np.hstack([Us, np.zeros((Us.shape[0], self._ns))])  # slacks of the soft bounds 0
        return self._plan_from(Xs, Us, x)

    def _initial_control(self) -> np.ndarray:
        """The OCP's input at the start (the "previous control" of the first input-rate term)."""
        u = self.reference_lap.controls(self.t0)[0, self._iu_applied]
        return np.clip(u, self.spec.lbu[: self.nu], self.spec.ubu[: self.nu])
