"""Robust multi-stage NMPC on a scenario tree (`MultiStageNMPC`), in the way of do-mpc's.

The tree (`singletrack.mpc.nmpc.scenarios.ScenarioTree`) has S scenarios, each a set of the
prediction model's parameters (e.g. h_b, mass and tire stiffness at +-20 %), and robust horizon 1:
it branches once, at the root.  Every scenario s has its own plan ``(x^s_k, u^s_k)`` predicted
with its own parameters; the first input is shared (non-anticipativity: it is applied before the
true parameters reveal themselves), the later ones are each scenario's own (recourse):

    min  sum_s omega_s J(x^s, u^s; p_s)
    s.t. x^s_0 = x_meas,   x^s_{k+1} = F(x^s_k, u^s_k; p_s),   u^s_0 = u^1_0   (s = 2..S),
         each scenario's bounds and constraint rows with its own parameters,

with ``J`` the nominal controller's least-squares cost (its stage, terminal and input-rate terms,
weights and references) and ``omega_s`` the tree's weights (mean 1: `ScenarioTree`).  (Lucia,
Finkler & Engell, J. Process Control 23 (2013) 1306; do-mpc's ``n_robust = 1``.)

How it is built on the general builder (`singletrack.mpc.nmpc.builder.NMPC`): a *stacked* model
whose state is the S scenarios' states and whose control is S copies of the controls (`stack_model`;
scenario 1's come first and carry the model's names, so the builder's "leading states and controls
are the plant's" holds, and the applied control is scenario 1's first one), a stacked `NMPCProblem`
(`stack_problem`: every term of the nominal problem once per scenario, as a residual read through
that scenario's names and parameters, its reference the nominal controller's reference block, a
node parameter), the input rates of scenarios 2..S (`MultiStageNMPC._residuals`) and the
non-anticipativity rows ``u^s_0 - u^1_0 = 0`` on stage 0 (`MultiStageNMPC._path_constraints`).
What the nominal controller knows of its task (its reference or path, its controller states, its
fresh plans) is asked of it, on scenario 1's plan: `MultiStageNMPC` wraps a built nominal
controller (`NMPCTracking`, `NMPCPathFollowing`, or any `NMPC` with fixed parameters).

Node 0 is shared: every scenario starts from the measured state and the nominal controller's
controller states (e.g. the path parameter) of scenario 1's shifted plan.

Normal loads (no wheel lift).  The Ch.2 model keeps both wheels on the ground, so a run is physical
only while the loads (2.31) are positive (the comparison's success rule).  Every scenario gets the
soft bounds ``F_fz^s, F_rz^s >= LOAD_MARGIN_N`` on its own loads (its own h_b, m and tires: the
load transfer ``h_b cos(phi_b) m a_Bx / l`` grows with h_b), on stages 1..N-1 (the builder's soft
bounds) and on stage 0, where the measured state and the shared first input set the load of the
interval the plant is about to run.  Without them, on agile-eight with the plant's h_b +20 %, the
tree braked with both wheels (slip ratios 0.03-0.05) until the rear load neared 0 (minima 22-32 N
at 0.40, 3.36, 8.60 and 13.78 s) and lifted the rear wheel at 18.98 s (-12 N;
``bench/multistage_cases.py``); the nominal NMPC has no load rows (`NMPCOptions.load_constraints`
off), so they are the tree's own.

Cost: the QP has S times the nominal variables and rows.  Measured in one process against the
nominal NMPC (``bench/multistage.py``, agile-eight, S = 7, N = 40, without the load bounds): 99-112 ms
of process CPU per RTI step against 12.9-13.3 ms (7.5-8.7x).  The stacked QP data with the load
bounds are 7.5 MB of C on agile-eight (4.8 MB on eight-tracking); gcc -O1 took 118 s (71 s) of CPU
and 382 s (471 s) of wall time at load 7-9 on 2 cores, -O0 31 s (16 s) of CPU, and one evaluation
takes 39 ms (-O1), 51 ms (-O0) or 184 ms (CasADi's VM) of CPU on agile-eight
(``bench/multistage_compile.py``).  Under a heavier load the wall time passes `compile_function`'s
default 600 s limit, so the tree compiles with its own `MULTISTAGE_COMPILE` (``compile_options``;
the shared object is cached by source hash, so only the first build pays).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import casadi as ca
import numpy as np

from singletrack._validate import finite, instance_of, one_of, positive
from singletrack.codegen import CompileOptions
from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.mpc.nmpc.builder import NMPC
from singletrack.mpc.nmpc.path import NMPCPathFollowing
from singletrack.mpc.nmpc.problem import NMPCProblem, Variables
from singletrack.mpc.nmpc.scenarios import ScenarioTree

__all__ = ["MultiStageNMPC", "stack_model", "stack_problem", "scenario_name", "LOAD_MARGIN_N", "LOAD_SLACK_WEIGHT",
           "LOAD_OUTPUTS", "MULTISTAGE_COMPILE", "MULTISTAGE_BACKUP_QPSOL"]

#: Name of the node parameter that carries the nominal controller's reference block.
NOMINAL_REF = "nominal_reference"
#: The normal loads of the Ch.2 motorcycle, outputs of its model ((2.31): the pitch balance with the
#: load transfer ``h_b cos(phi_b) m a_Bx / l``), the expressions the lap-tracking NMPC bounds
#: (`singletrack.mpc.lap_tracking.lap_tracking_problem`'s ``load_margin``) and the OCP's rows
#: ``F_fz, F_rz >= 0`` (`singletrack.ocp.contact_limits.tire_and_steer_rows`).
LOAD_OUTPUTS = ("F_fz", "F_rz")
#: Slack weight of the soft load bounds, 1/N^2 per s: the lap-tracking NMPC's
#: (`singletrack.mpc.lap_tracking.LOAD_SLACK_WEIGHT`).  Against the compared path-following NMPC's
#: contouring weight 10 1/(m^2 s), 10 N of violation costs as much as 3.2 m of contouring error
#: (1 x 10^2 = 10 x 3.2^2): the load bound outranks tracking.
LOAD_SLACK_WEIGHT = 1.0
#: Margin of the soft load bounds ``F_z >= LOAD_MARGIN_N`` of every scenario, N.  The bounds hold at
#: the plan's nodes, ``dt`` = 50 ms apart; between two nodes (and within the 20 ms the plant holds an
#: input) the load moves with the state.  Measured on agile-eight, h_b +20 %, seed 0, without the
#: bounds (the run that lifted the rear wheel at 18.98 s): with the input held, the rear load moved by
#: at most 13.8 N in 15 ms (0.92 N/ms), i.e. 46 N over one node interval; rounded up to 50 N.  The
#: smooth prediction's loads against the exact tire law's are not a reason here: on a grid of roll
#: 0-50 deg, speed 6-14 m/s, steer 0-0.05 and slip ratios within the actuator limits they differ by
#: 1e-7 N (the coupled law's smoothing acts at its caps only).
LOAD_MARGIN_N = 50.0
#: How the stacked QP data are compiled (`MultiStageNMPC.compile_options`): their C source is S times
#: the nominal's and gcc needs minutes, past `compile_function`'s default 600 s wall limit on a loaded
#: machine; the limit here is an hour.  -O1, not -O0: on agile-eight it compiled in 118 s of CPU
#: against 31 s, but one evaluation takes 39 ms against 51 ms, which a run of 400+ steps repays
#: (module docstring, ``bench/multistage_compile.py``).
MULTISTAGE_COMPILE = CompileOptions(flags=("-O1",), timeout_s=3600.0)
#: Second QP solver of the tree when its nominal controller has one (the path follower's
#: `PathFollowingOptions.backup_qpsol`, proxqp by default): OSQP with 20000 iterations.  proxqp on the
#: stacked QP (5110 variables on agile-eight) was too slow: 20 min into the first Monte Carlo
#: campaign (agile-eight, 8 s runs, seed 0, load 10-14 on 2 cores) no multi-stage case had finished,
#: and py-spy dumps about 2 min apart found both workers inside the proxqp backup call, one in the 30
#: initial iterations of `reset`, one in a step (the previous session saw single proxqp calls of the
#: nominal path follower run over 5 min).  A step that long fails a real-time controller anyway;
#: OSQP's iteration limit bounds the backup's cost.
MULTISTAGE_BACKUP_QPSOL = "osqp"


def scenario_name(name: str, s: int) -> str:
    """The stacked model's name of variable ``name`` of scenario ``s`` (0-based): ``name`` for s = 0."""
    return name if s == 0 else f"{name}__s{s + 1}"


def stack_model(model: Model, scales: np.ndarray) -> Model:
    """The S scenarios of ``model`` side by side: state ``(x^1, ..., x^S)``, control ``(u^1, ..., u^S)``.

    Parameters
    ----------
    model : Model
        The nominal prediction model (it may carry controller states and controls).
    scales : numpy.ndarray, shape (S, n_p)
        Parameter multipliers of each scenario (`ScenarioTree.resolve`): scenario s predicts with
        ``p * scales[s]``, ``p`` the stacked model's (nominal) parameters.

    Returns
    -------
    Model
        ``xdot^s = f(x^s, u^s, p * scales[s])``; variables and outputs of scenario s named by
        `scenario_name`; bounds and units the model's, repeated.
    """
    S, nx, nu = scales.shape[0], model.nx, model.nu
    x, u, p = ca.SX.sym("x", S * nx), ca.SX.sym("u", S * nu), ca.SX.sym("p", model.n_p)
    xdot, outputs = [], {}
    for s in range(S):
        xs, us, ps = x[s * nx:(s + 1) * nx], u[s * nu:(s + 1) * nu], p * ca.DM(scales[s])
        xdot.append(model.f(xs, us, ps))
        if model.output_function is not None and model.output_units:
            out = model.output_function(x=xs, u=us, p=ps)
            outputs.update({scenario_name(k, s): (out[k], unit) for k, unit in model.output_units.items()})
    rep = lambda names: [scenario_name(n, s) for s in range(S) for n in names]  # noqa: E731
    return Model.from_casadi(
        f"{model.name}_ms{S}", x, u, ca.vertcat(*xdot), p, state_names=rep(model.state_names),
        control_names=rep(model.control_names), parameter_names=list(model.parameter_names),
        p_default=model.p_default, state_units=list(model.x.units) * S, control_units=list(model.u.units) * S,
        parameter_units=list(model.p.units),
        state_bounds=(np.tile(model.x.lower, S), np.tile(model.x.upper, S)),
        control_bounds=(np.tile(model.u.lower, S), np.tile(model.u.upper, S)), outputs=outputs)


class _ScenarioView(Mapping):
    """One scenario's symbols by the nominal model's names (a `Variables` of the stacked model read
    through `scenario_name`), its parameters scaled, node parameters from the nominal reference block."""

    def __init__(self, v, s: int, scale: np.ndarray, model: Model, node_rows: dict) -> None:
        self.v, self.s, self.scale, self.model, self.node_rows = v, s, scale, model, node_rows

    def __getitem__(self, name: str):
        if name in self.node_rows:
            return self.v[NOMINAL_REF][self.node_rows[name]]
        if name in self.model.parameter_names:
            return self.v[name] * float(self.scale[self.model.parameter_names.index(name)])
        return self.v[scenario_name(name, self.s)]

    def __iter__(self):
        return iter(self.model.state_names)

    def __len__(self) -> int:
        return self.model.nx


def stack_problem(spec, scales: np.ndarray, weights: np.ndarray, load_margin: float | None = None,
                  load_slack_weight: float = LOAD_SLACK_WEIGHT) -> NMPCProblem:
    """The nominal `ResolvedProblem` ``spec`` once per scenario, on `stack_model`'s names.

    Every stage and terminal term of scenario s becomes a residual ``t(view_s) - r_t`` with weights
    ``omega_s w_t`` (``r_t`` the nominal reference rows, read from the node parameter
    `NOMINAL_REF`), output bounds and constraint rows become constraint rows of each scenario, and
    the input rates of scenario 1 (the applied controls) stay input rates (``omega_1 w``; those of
    the other scenarios are `MultiStageNMPC._residuals`).  State and control bounds are the
    stacked model's (the nominal spec's, repeated: `MultiStageNMPC`).

    ``load_margin`` (N; None: none): soft bounds ``F_fz^s, F_rz^s >= load_margin`` on every
    scenario's normal loads (the model's outputs (2.31), with that scenario's h_b, m and tires), slack
    weight ``omega_s load_slack_weight`` (1/N^2 per s); `LOAD_MARGIN_N` says why.

    Raises
    ------
    ConfigError
        If the nominal problem has soft bounds (their slack controls are the builder's, not the
        model's; no nominal controller of the toolbox uses them).
    """
    if spec.soft:
        raise ConfigError("stack_problem: the nominal problem has soft bounds; accepted: a problem without "
                          "soft_bounds (write soft constraints as constraint rows with slack controls)")
    base, problem = spec.model, spec.problem
    raw = {"stage": dict(problem.stage), "terminal": dict(problem.terminal)}

    def view(v, s):
        return _ScenarioView(v, s, scales[s], base, spec.node_rows)

    def residual(t, s):
        return lambda v: t.value(view(v, s), problem) - v[NOMINAL_REF][t.ref_rows]

    def constraint(fn, s):
        return lambda v: fn(view(v, s))

    residuals, stage, terminal, constraints = {}, {}, {}, {}
    for s in range(scales.shape[0]):
        om = float(weights[s])
        for where, terms, out in (("stage", spec.stage, stage), ("terminal", spec.terminal, terminal)):
            for t in terms:
                key = f"{where}:{t.name}:{s + 1}"
                residuals[key] = residual(t, s)
                out[key] = tuple(om * w for w in raw[where][t.name])
        for name, lo, hi in spec.output_bounds:
            constraints[f"bound:{name}:{s + 1}"] = (constraint(lambda v, n=name: v[n], s), lo, hi)
        for name, fn, lo, hi in spec.constraints:
            constraints[f"{name}:{s + 1}"] = (constraint(fn, s), lo, hi)
    rates = {n: float(weights[0]) * w for n, w in problem.input_rates}
    soft = None
    if load_margin is not None:
        finite("stack_problem.load_margin", load_margin, unit="N")
        positive("stack_problem.load_slack_weight", load_slack_weight)
        soft = {scenario_name(n, s): (float(load_margin), math.inf, float(weights[s]) * load_slack_weight)
                for s in range(scales.shape[0]) for n in LOAD_OUTPUTS}
    return NMPCProblem(stage=stage, terminal=terminal, input_rates=rates, residuals=residuals,
                       constraints=constraints, soft_bounds=soft, node_parameters={NOMINAL_REF: spec.n_ref})


class MultiStageNMPC(NMPC):
    """Robust multi-stage NMPC of a nominal builder NMPC over a scenario tree (a `Controller`).

    Parameters
    ----------
    nominal : NMPC
        A built nominal controller (`NMPCTracking`, `NMPCPathFollowing`, ...): its cost, bounds,
        constraints, options and task (reference, controller states, fresh plans) are the tree's.
        It keeps its own problem; this controller asks it for references and plans only.
    tree : ScenarioTree, optional
        Default `ScenarioTree()`: h_b, mass and tire stiffness at +-20 %, nominal and the six
        one-at-a-time extremes (7 scenarios).
    load_margin : float or None
        Soft bounds ``F_fz^s, F_rz^s >= load_margin`` (N) on every scenario (`LOAD_MARGIN_N`); None: none.
    load_slack_weight : float
        Their slack weight, 1/N^2 per s (`LOAD_SLACK_WEIGHT`).
    compile_options : CompileOptions
        Compiler flags and wall-time limit of the stacked QP data when the nominal options ask for
        compiled code (`NMPCOptions.codegen`, RTI with structured QP data, serial); default
        `MULTISTAGE_COMPILE`.  If compiling fails or times out, the QP data run in CasADi's VM.
    backup_qpsol : {"osqp", "proxqp", "qrqp"} or None
        Second QP solver of a failed step when the nominal controller has one (the path follower);
        default `MULTISTAGE_BACKUP_QPSOL`; None: none.

    Attributes
    ----------
    tree : ScenarioTree
    scales : numpy.ndarray, shape (S, n_p)
        Parameter multipliers of each scenario.
    S : int

    Raises
    ------
    ConfigError
        Before anything is built: on a scenario name that is not a parameter of the model, a
        range or multiplier that is not physical (`ScenarioTree`), a nominal problem with soft bounds.
    """

    def __init__(self, nominal: NMPC, tree: ScenarioTree | None = None, load_margin: float | None = LOAD_MARGIN_N,
                 load_slack_weight: float = LOAD_SLACK_WEIGHT,
                 compile_options: CompileOptions = MULTISTAGE_COMPILE,
                 backup_qpsol: str | None = MULTISTAGE_BACKUP_QPSOL) -> None:
        instance_of("MultiStageNMPC.nominal", nominal, NMPC, "built NMPC (NMPCTracking, NMPCPathFollowing, ...)")
        self.compile_options = instance_of("MultiStageNMPC.compile_options", compile_options, CompileOptions)
        if backup_qpsol is not None:
            one_of("MultiStageNMPC.backup_qpsol", backup_qpsol, ("osqp", "proxqp", "qrqp"))
        tree = ScenarioTree() if tree is None else tree
        instance_of("MultiStageNMPC.tree", tree, ScenarioTree)
        self.tree, self.nominal = tree, nominal
        self.scales = tree.resolve(nominal.prediction)
        self.S = len(tree)
        base = nominal.prediction
        if load_margin is not None:
            missing = [n for n in LOAD_OUTPUTS if n not in base.output_units]
            if missing:
                raise ConfigError(f"MultiStageNMPC.load_margin = {load_margin!r} N: the prediction model "
                                  f"{base.name!r} has no output {missing[0]!r}; accepted: None, or a model with "
                                  f"the normal loads {list(LOAD_OUTPUTS)} as outputs")
        self.load_margin = None if load_margin is None else finite("MultiStageNMPC.load_margin", load_margin,
                                                                    unit="N")
        self._nxb, self._nub = base.nx, base.nu
        problem = stack_problem(nominal.spec, self.scales, tree.weights, self.load_margin, load_slack_weight)
        pred = stack_model(_with_bounds(base, nominal.spec), self.scales)
        self._reinit_resets_failures = nominal._reinit_resets_failures
        self._rates = [(base.control_names.index(n), w) for n, w in nominal.spec.problem.input_rates if w > 0]
        super().__init__(nominal.model, problem, nominal.options, nominal.parameters, prediction=pred,
                         fixed_parameters=nominal._fixed)
        self._nominal_rows = self.spec.node_rows[NOMINAL_REF]
        self._backup_qp = None
        self.path_options = po = getattr(nominal, "path_options", None)
        if self.options.mode == "rti" and getattr(nominal, "_backup_qp", None) is not None and backup_qpsol:
            from singletrack.mpc.nmpc.path import _BACKUP_QP_OPTIONS
            self.path_options = replace(po, backup_qpsol=backup_qpsol)  # its name in the step's status
            qd = self.problem.qp_data
            self._backup_qp = ca.conic("nmpc_ms_qp_backup", backup_qpsol,
                                       {"h": qd.sparsity_out(0), "a": qd.sparsity_out(2)},
                                       _BACKUP_QP_OPTIONS[backup_qpsol])

    # ------------------------------------------------------------------ the stacked problem
    def _residuals(self, X, U, q):
        """The builder's rows (scenario 1's input rates among them) and the input rates of scenarios 2..S."""
        res = [super()._residuals(X, U, q)]
        if self._rates:
            u_prev, nub, sq = self._split_q(q)[1], self._nub, math.sqrt(self.options.dt)
            for s in range(1, self.S):
                om = float(self.tree.weights[s])
                for k in range(self.options.horizon):
                    for j, w in self._rates:
                        prev = u_prev[j] if k == 0 else U[k - 1][s * nub + j]
                        res.append(sq * math.sqrt(om * w) * (U[k][s * nub + j] - prev))
        return ca.vertcat(*res)

    def _path_constraints(self, k, xk, uk, ps=None):
        """Stage 0: non-anticipativity ``u^s_0 - u^1_0 = 0``, s = 2..S (the whole first control);
        stages 1..N-1: each scenario's rows (the builder's)."""
        if k > 0:
            return super()._path_constraints(k, xk, uk, ps)
        nub, g, lb, ub = self._nub, [], [], []
        if self.S > 1:
            g.append(ca.vertcat(*[uk[s * nub:(s + 1) * nub] - uk[:nub] for s in range(1, self.S)]))
            lb += [0.0] * ((self.S - 1) * nub)
            ub += [0.0] * ((self.S - 1) * nub)
        if self.load_margin is not None:
            # the loads of the first interval: the measured state with the first input (the applied one:
            # the loads (2.31) depend on it through a_Bx), which the builder's rows (stages 1..N-1) miss
            npu = self.prediction.nu
            v = Variables(self.prediction, xk, uk[:npu], self._p_symbol(ca.SX(0, 1) if ps is None else ps),
                          "MultiStageNMPC stage 0")
            for j, (name, lo, _hi, _w) in enumerate(self.spec.soft):
                g.append(v[name] + uk[npu + j])
                lb.append(lo)
                ub.append(math.inf)
        return (ca.vertcat(*g), lb, ub) if g else None

    # ------------------------------------------------------------------ scenario 1 <-> the nominal controller
    def scenario_plan(self, w: np.ndarray, s: int = 0) -> np.ndarray:
        """Scenario ``s``'s plan (0-based) as a decision vector of the nominal problem."""
        Xs, Us = self.problem.split(w)
        nxb, nub = self._nxb, self._nub
        return self.nominal.problem.join(Xs[:, s * nxb:(s + 1) * nxb], Us[:, s * nub:(s + 1) * nub])

    def scenario_plans(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The current plan of every scenario: states ``(N+1, nx)`` and controls ``(N, nu)`` of the nominal problem."""
        Xs, Us = self.plan()
        nxb, nub = self._nxb, self._nub
        return [(Xs[:, s * nxb:(s + 1) * nxb], Us[:, s * nub:(s + 1) * nub]) for s in range(self.S)]

    def _sync(self) -> None:
        self.nominal._u_prev = self._u_prev.copy()

    def _initial_control(self) -> np.ndarray:
        return self.nominal._initial_control()

    def _fresh_plan(self, t, x, stale=None):
        """The nominal controller's fresh plan, for every scenario."""
        self._sync()
        wb = self.nominal._fresh_plan(t, x, None if stale is None else self.scenario_plan(stale))
        Xb, Ub = self.nominal.problem.split(wb)
        Us = np.hstack([np.tile(Ub, (1, self.S)), np.zeros((Ub.shape[0], self._ns))])  # load slacks 0
        return self._plan_from(np.tile(Xb, (1, self.S)), Us, x)

    def _node0(self, x, w0):
        """The shared root: the nominal controller's node 0 from scenario 1's shifted plan, for every scenario."""
        return np.tile(self.nominal._node0(x, self.scenario_plan(w0)), self.S)

    def _problem_parameters(self, t, x, w):
        """``(node 0, q)`` with the nominal controller's reference block (computed on scenario 1's plan)."""
        self._sync()
        self.nominal._problem_parameters(t, x, self.scenario_plan(w))
        self._ref[self._nominal_rows, :] = self.nominal._ref
        return self._pack(w[: self.prediction.nx], self._ref)

    def _finish_step(self, t, x, node0, stats):
        info = dict(self.nominal._finish_step(t, x, node0[: self._nxb], stats))
        info["backup_qp"] = bool(stats.get("backup_qp", False))
        return info

    # ------------------------------------------------------------------ the RTI step
    #: One RTI step with the path-following NMPC's bound check of its result and its second QP
    #: solver (`NMPCPathFollowing._rti_step`; they read ``problem``, ``options``, ``_backup_qp`` and,
    #: with a backup, ``path_options`` only): for every nominal controller, the check is the same.
    _rti_step = NMPCPathFollowing._rti_step
    _checked = NMPCPathFollowing._checked


def _with_bounds(model: Model, spec) -> Model:
    """``model`` with the nominal problem's state and control bounds as its own (the stacked model repeats them)."""
    if (np.array_equal(model.x.lower, spec.lbx) and np.array_equal(model.x.upper, spec.ubx)
            and np.array_equal(model.u.lower, spec.lbu) and np.array_equal(model.u.upper, spec.ubu)):
        return model
    x, u, p = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu), ca.SX.sym("p", model.n_p)
    out = model.output_function(x=x, u=u, p=p) if model.output_function is not None and model.output_units else {}
    return Model.from_casadi(
        model.name, x, u, model.f(x, u, p), p, state_names=list(model.state_names),
        control_names=list(model.control_names), parameter_names=list(model.parameter_names),
        p_default=model.p_default, state_units=list(model.x.units), control_units=list(model.u.units),
        parameter_units=list(model.p.units), state_bounds=(spec.lbx, spec.ubx), control_bounds=(spec.lbu, spec.ubu),
        outputs={k: (out[k], unit) for k, unit in model.output_units.items()})
