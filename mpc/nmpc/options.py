"""Options of the NMPC controllers: weights, limits, horizon and solver, path following.

`NMPCOptions` (with its `NMPCWeights` and `NMPCLimits`) configures every
`RecedingHorizonController` (`singletrack.mpc.nmpc.receding`); `PathFollowingOptions` adds the
path-following part of `NMPCPathFollowing`.  All are frozen dataclasses validated on construction
(`singletrack._validate`: a `ConfigError` names the field, its value and what is accepted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np

from singletrack._validate import finite, integer, nonnegative, one_of, positive
from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import CONTROL_NAMES, motorcycle_actuator_limits
from singletrack.models.limits import ActuatorLimits

__all__ = ["NMPCWeights", "NMPCLimits", "NMPCOptions", "PathFollowingOptions"]

#: `NMPCLimits` keyword -> (control name, bounds as a function of the keyword's value).  The
#: bounds are those of `motorcycle_actuator_limits`: front brakes only, rear both ways (Remark 2.3).
_ACTUATOR_KEYWORDS = {"omega_sigma_max": "omega_sigma", "lambda_front_max": "lambda_fs",
                      "lambda_rear_max": "lambda_rs"}


@dataclass(frozen=True)
class NMPCWeights:
    """Cost weights (SI units of the penalized quantities; stage terms are integrated over dt).

    ``inputs`` and ``input_rates`` are per control, in the order of the model's ``control_names``
    (the motorcycle's ``omega_sigma, lambda_fs, lambda_rs``).
    """

    position: float = 10.0
    terminal_position: float = 50.0
    speed: float = 1.0
    heading: float = 10.0
    terminal_heading: float = 10.0
    roll: float = 10.0
    roll_rate: float = 1.0
    terminal_roll: float = 50.0
    terminal_roll_rate: float = 5.0
    inputs: tuple[float, float, float] = (1.0, 10.0, 10.0)
    input_rates: tuple[float, float, float] = (10.0, 100.0, 100.0)


@dataclass(frozen=True, init=False)
class NMPCLimits:
    """Physical limits of the plan; the input limits are the EIC baseline's, so the comparison is fair.

    Parameters
    ----------
    actuators : ActuatorLimits, optional
        Input limits by control name; default `motorcycle_actuator_limits()` (steering rate 1/s,
        slip ratios 0.1).
    sigma_max : float
        Steering limit (sigma = tan of the kinematic steer angle), 1; a state bound.
    roll_max : float
        Roll limit of the plan, rad.
    lateral_slip_max : float
        Limit of the camber-equivalent lateral slips ``lambda_feq``, ``lambda_req`` (outputs of
        (2.29)-(2.30)), 1; default 0.09, inside the linear range ``tan(lambda_gm) = 0.105`` of
        Table 2.1.  ``inf`` disables the constraint.
    omega_sigma_max, lambda_front_max, lambda_rear_max : float, optional
        Shorthands that set the motorcycle's ``omega_sigma``, ``lambda_fs``, ``lambda_rs`` entries of
        ``actuators`` as `motorcycle_actuator_limits` does (1/s, 1, 1; front brakes only, rear both
        ways, Remark 2.3); ``dataclasses.replace(limits, lambda_front_max=...)`` works too.

    Attributes
    ----------
    actuators, sigma_max, roll_max, lateral_slip_max
        As given.
    omega_sigma_max, lambda_front_max, lambda_rear_max : float
        Upper limits of ``omega_sigma``, ``lambda_fs``, ``lambda_rs`` read from ``actuators``.
    """

    actuators: ActuatorLimits
    sigma_max: float
    roll_max: float
    lateral_slip_max: float

    def __init__(self, *, actuators: ActuatorLimits | None = None, sigma_max: float = 0.5,
                 roll_max: float = math.radians(55.0), lateral_slip_max: float = 0.09,
                 omega_sigma_max: float | None = None, lambda_front_max: float | None = None,
                 lambda_rear_max: float | None = None) -> None:
        given = {k: v for k, v in (("omega_sigma_max", omega_sigma_max), ("lambda_front_max", lambda_front_max),
                                   ("lambda_rear_max", lambda_rear_max)) if v is not None}
        for name, v in given.items():
            positive(f"NMPCLimits.{name}", v)
        if actuators is None:
            actuators = motorcycle_actuator_limits(**given)
        elif not isinstance(actuators, ActuatorLimits):
            raise ConfigError(f"NMPCLimits.actuators of type {type(actuators).__name__}; accepted: ActuatorLimits")
        elif given:
            shorthand = motorcycle_actuator_limits(**given)
            actuators = actuators.replace(**{_ACTUATOR_KEYWORDS[k]: shorthand[_ACTUATOR_KEYWORDS[k]] for k in given})
        for name, v in (("sigma_max", sigma_max), ("roll_max", roll_max), ("lateral_slip_max", lateral_slip_max)):
            positive(f"NMPCLimits.{name}", v, allow_inf=True)
        object.__setattr__(self, "actuators", actuators)
        object.__setattr__(self, "sigma_max", sigma_max)
        object.__setattr__(self, "roll_max", roll_max)
        object.__setattr__(self, "lateral_slip_max", lateral_slip_max)

    @property
    def omega_sigma_max(self) -> float:
        """Steering-rate limit, 1/s."""
        return self.actuators["omega_sigma"][1]

    @property
    def lambda_front_max(self) -> float:
        """Front slip-ratio limit (front brakes only), 1."""
        return self.actuators["lambda_fs"][1]

    @property
    def lambda_rear_max(self) -> float:
        """Rear slip-ratio limit, 1."""
        return self.actuators["lambda_rs"][1]

    @property
    def u_lower(self) -> np.ndarray:
        """Lower input limits in the motorcycle's control order (`CONTROL_NAMES`), shape (3,).

        The controllers use ``actuators.lower(model.control_names)``; this is the motorcycle's view.
        """
        return self.actuators.lower(CONTROL_NAMES)

    @property
    def u_upper(self) -> np.ndarray:
        """Upper input limits in the motorcycle's control order (`CONTROL_NAMES`), shape (3,)."""
        return self.actuators.upper(CONTROL_NAMES)


@dataclass(frozen=True)
class NMPCOptions:
    """Horizon, transcription and solver.

    Attributes
    ----------
    horizon : int
        Number of intervals N (40: a 2 s horizon at dt = 0.05 s, eight roll time constants).
    dt : float
        Interval length, s (the prediction step; the control period may be shorter).
    mode : {"nlp", "rti"}
    solver : {"ipopt", "fatrop"}
        NLP solver of mode "nlp".
    qpsol : {"hpipm", "osqp", "qrqp", "qpoases", "proxqp", "qpoases-condensed", "daqp-condensed"}
        QP solver of mode "rti" (a `casadi.conic` plugin).  "hpipm" solves the QP in OCP form (the
        previous control lifted into the state, `singletrack.mpc.nmpc.riccati`) with HPIPM's Riccati
        interior point; the others the QP over the original variables (OSQP warm-started with the
        previous multipliers).  OSQP stays the default: on the eight-tracking QPs HPIPM (through
        casadi) took 1.5x OSQP's CPU time for the same plans (bench/nmpc.py, shooting.py's notes).
        "qpoases-condensed" eliminates the states (`singletrack.mpc.nmpc.condensing`: a dense QP in
        the N nu inputs, the state bounds as general rows) and solves it with qpOASES hot-started
        from the previous active set; same steps as the sparse QP's to ~1e-9 (needs
        ``qp_data="structured"``).  "daqp-condensed" condenses inside the compiled QP-data
        function itself (`singletrack.mpc.nmpc.dense_qp`: no numpy condensing) and solves the dense
        QP with DAQP hot-started (its least-distance form from LAPACK's Cholesky factor); same
        steps as the sparse QP's to rounding (<= 1.2e-8 measured on eight-tracking QPs); backups
        (``rti_step(qp=...)``) solve the sparse QP, and so does the step itself (by OSQP, flagged
        ``sparse_fallback``) when the condensed Hessian is not numerically positive definite
        (unstable predicted dynamics over the horizon).
    max_iter : int
        Iteration cap of mode "nlp".
    substeps : int
        RK4 steps per interval.  The lateral tire mode is stiff at low speed (eigenvalue about
        ``-750/v_rx`` 1/s: the model Jacobian on the straight run, smooth and coupled-smooth tires,
        gives -252 at 3 m/s, -153 at 5 m/s), and RK4 is stable only for ``|lambda| h < 2.785``;
        with one step of 0.05 s the prediction diverges below ~13 m/s (``|eig(A_d)| = 75`` at
        5 m/s, where the exact value is 1.2).  The default 4 (h = 12.5 ms) is stable above
        ~3.4 m/s: the largest ``|R(h lambda)|`` of RK4 over the Jacobian's eigenvalues is 1.14 at
        3.3 m/s and 1.07 at 3.35 m/s (the stiff mode; the exact map's largest is the capsize mode's
        1.046), 1.046 from 3.4 m/s on; 9.9 at 2 m/s (issue 16: not stable down to ~2 m/s).
        With ``integrator="radau"``: Radau IIA steps per interval.
    integrator : {"rk4", "radau"}
        The prediction's interval map (NLP dynamics and RTI sensitivities).  "rk4": ``substeps``
        explicit RK4 steps (`singletrack.codegen.rk4_sensitivities`).  "radau": ``substeps`` steps
        of ``collocation_stages``-stage Radau IIA (L-stable), solved by a fixed number of Newton
        iterations, sensitivities by the implicit function theorem
        (`singletrack.mpc.nmpc.collocation`).  Measured on eight-tracking (bench/nmpc.py --goal): 2
        steps of the 2-stage method have a one-interval error (against RK4 with 64 substeps) of
        2.6e-4 rad/s in the roll rate against 3.1e-4 for 4 RK4 substeps, at a third of the CPU time
        of the mapped stage sensitivities (0.60 against 1.82 ms at N = 40).  Not the default: the
        default's closed loops are the reference of the other controllers' measurements.
    collocation_stages : int
        Stages s of ``integrator="radau"`` (order 2s - 1).
    newton_iterations : int
        Full Newton iterations per Radau step after the linearly implicit predictor.
    load_constraints : bool
        Constrain the normal loads ``F_fz, F_rz >= 0`` (through the model's output function).
    slip_constraints : bool
        Constrain the lateral slips (`NMPCLimits.lateral_slip_max`).
    warm_start_duals : bool
        Pass the previous multipliers to Ipopt (``warm_start_init_point``); off by default.
    hessian : {"auto", "exact", "limited-memory", "gauss-newton"}
        Lagrangian Hessian.  Mode "rti" always uses Gauss-Newton ``2 J_r'J_r`` (PSD; "auto" or
        "gauss-newton"); mode "nlp" accepts "auto" (= "exact") or "limited-memory".
    regularization : float
        Levenberg-Marquardt term ``mu`` added as ``2 mu I`` to the RTI Hessian (damps the step of
        variables without a cost term), 1/(unit of w)^2.  0 gives the plain Gauss-Newton step.
    reinit_after : int
        Failed steps in a row after which the plan is re-initialized from the reference.
    init_iterations : int
        Gauss-Newton iterations on the first problem at `reset` (mode "rti"), to start from a
        converged plan.
    qp_tolerance : float
        OSQP's eps_abs = eps_rel (an RTI step needs no more accuracy than its linearization).
    max_cpu_time : float
        Ipopt CPU-time limit per solve, s; 0 for none.  A solve that hits it is a failure (fallback).
    qp_data : {"structured", "monolithic"}
        How mode "rti" evaluates the QP data: "structured" (default) maps ONE stage function (the
        interval's RK4 map with its Jacobians by forward sensitivity propagation,
        `singletrack.codegen.rk4_sensitivities`) over the N stages and assembles the banded
        constraint Jacobian from its blocks; "monolithic" differentiates the whole-horizon SX graph
        at once (the first implementation, kept as the reference: same numbers to rounding).
    codegen : bool
        Compile the structured QP data to C with the machine's C compiler (cached,
        `singletrack.codegen.compile_function`; gcc -O1 ~5 s at N = 40 the first time); without a
        compiler the QP data run in CasADi's virtual machine.  Ignored for ``qp_data="monolithic"``.
    threads : int
        Threads of the mapped stage functions of the structured RTI QP data (``map(N, "thread",
        threads)``, `MultipleShootingProblem`); 1 (default): serial, the whole QP-data function
        compiled as one.  Not with ``qpsol="hpipm"``.
    hpipm_options : dict
        Entries of HPIPM's option dict (casadi's ``hpipm``, e.g. ``{"warm_start": 1}``; stored as a
        sorted tuple of pairs) over
        `singletrack.mpc.nmpc.riccati.HPIPM_DEFAULTS`; used with ``qpsol="hpipm"`` only.
    weights : NMPCWeights
    limits : NMPCLimits
    """

    horizon: int = 40
    dt: float = 0.05
    mode: Literal["nlp", "rti"] = "rti"
    solver: Literal["ipopt", "fatrop"] = "ipopt"
    qpsol: Literal["hpipm", "osqp", "qrqp", "qpoases", "proxqp", "qpoases-condensed", "daqp-condensed"] = "osqp"
    max_iter: int = 200
    substeps: int = 4
    integrator: Literal["rk4", "radau"] = "rk4"
    collocation_stages: int = 2
    newton_iterations: int = 1
    load_constraints: bool = False
    slip_constraints: bool = True
    warm_start_duals: bool = False
    hessian: Literal["auto", "exact", "limited-memory", "gauss-newton"] = "auto"
    regularization: float = 1e-3
    reinit_after: int = 5
    init_iterations: int = 30
    max_cpu_time: float = 0.0
    qp_tolerance: float = 1e-4
    qp_data: Literal["structured", "monolithic"] = "structured"
    codegen: bool = True
    threads: int = 1
    hpipm_options: tuple = ()
    weights: NMPCWeights = field(default_factory=NMPCWeights)
    limits: NMPCLimits = field(default_factory=NMPCLimits)

    def __post_init__(self) -> None:
        integer("NMPCOptions.horizon", self.horizon, minimum=2)
        positive("NMPCOptions.dt", self.dt, unit="s")
        one_of("NMPCOptions.mode", self.mode, ("nlp", "rti"))
        one_of("NMPCOptions.solver", self.solver, ("ipopt", "fatrop"))
        one_of("NMPCOptions.qpsol", self.qpsol, ("hpipm", "osqp", "qrqp", "qpoases", "proxqp", "qpoases-condensed",
                                                 "daqp-condensed"))
        one_of("NMPCOptions.hessian", self.hessian, ("auto", "exact", "limited-memory", "gauss-newton"))
        if self.hessian == "gauss-newton" and self.mode != "rti":
            raise ConfigError("NMPCOptions.hessian = 'gauss-newton' needs mode = 'rti'; "
                              f"got mode = {self.mode!r}")
        if self.mode == "rti" and self.hessian in ("exact", "limited-memory"):
            raise ConfigError(f"NMPCOptions.hessian = {self.hessian!r} with mode 'rti'; "
                              "accepted: 'auto', 'gauss-newton' (the RTI QP is Gauss-Newton)")
        integer("NMPCOptions.max_iter", self.max_iter, minimum=1)
        integer("NMPCOptions.substeps", self.substeps, minimum=1)
        one_of("NMPCOptions.integrator", self.integrator, ("rk4", "radau"))
        integer("NMPCOptions.collocation_stages", self.collocation_stages, minimum=1)
        integer("NMPCOptions.newton_iterations", self.newton_iterations, minimum=0)
        nonnegative("NMPCOptions.regularization", self.regularization)
        integer("NMPCOptions.init_iterations", self.init_iterations, minimum=0)
        positive("NMPCOptions.qp_tolerance", self.qp_tolerance)
        integer("NMPCOptions.reinit_after", self.reinit_after, minimum=1)
        one_of("NMPCOptions.qp_data", self.qp_data, ("structured", "monolithic"))
        if not isinstance(self.codegen, bool):
            raise ConfigError(f"NMPCOptions.codegen = {self.codegen!r}; accepted: True, False")
        nonnegative("NMPCOptions.max_cpu_time", self.max_cpu_time, unit="s")
        if (self.qpsol in ("hpipm", "qpoases-condensed", "daqp-condensed") and self.mode == "rti"
                and self.qp_data != "structured"):
            raise ConfigError(f"NMPCOptions.qpsol = {self.qpsol!r} with qp_data = {self.qp_data!r}; accepted: "
                              "qp_data = 'structured' (the QP in OCP form is built from the stage blocks)")
        integer("NMPCOptions.threads", self.threads, minimum=1)
        if self.threads > 1 and self.qpsol == "hpipm" and self.mode == "rti":
            raise ConfigError(f"NMPCOptions.threads = {self.threads} with qpsol = 'hpipm'; accepted: threads = 1 "
                              "(the QP data in OCP form are compiled as one function)")
        ho = self.hpipm_options
        if isinstance(ho, dict):  # stored as sorted pairs: the options stay hashable
            object.__setattr__(self, "hpipm_options", tuple(sorted(ho.items())))
        elif not (isinstance(ho, tuple) and all(isinstance(e, tuple) and len(e) == 2 and isinstance(e[0], str)
                                                for e in ho)):
            raise ConfigError(f"NMPCOptions.hpipm_options = {ho!r}; accepted: a dict of HPIPM options")

    @property
    def resolved_hessian(self) -> str:
        """The Hessian actually used: ``"auto"`` resolved by the mode."""
        if self.hessian != "auto":
            return self.hessian
        return "gauss-newton" if self.mode == "rti" else "exact"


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
        Weight of ``(v_s - v_s,ref)^2`` (the progress reward, `singletrack.mpc.nmpc.path`).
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
    backup_max_iter : int
        Iteration cap of the second try when it is proxqp (its outer iterations; OSQP keeps 20000
        iterations of ~20 us, other plugins their own caps): what bounds its time, since casadi's
        interface offers no time limit for proxqp (and proxqp's inner loop keeps its own cap of
        1500).  Measured (issue 16) on the path-following QP at which the second try had run for
        more than 5 minutes (agile-eight,
        ``qpsol="daqp-condensed"`` with RK4, N = 40: 650 variables; OSQP at its iteration cap):
        about 0.1 s CPU per proxqp iteration (cap 5: 0.53 s, 20: 2.4 s, 50: 4.9 s, 100: 9.3 s, all
        without a solution), so the former cap of 1000 meant ~100 s CPU per step.  On a nominal
        eight-path QP (N = 10) proxqp needs 11-15 iterations (cap 10: not solved; 15: solved,
        tests/test_nmpc_path.py).  Default 30: twice that; a failed second try on the QP above
        ends after 4.7 s CPU (measured at load 13 on 2 cores; not within the 20 ms period: a bound,
        not real time) as a flagged fallback.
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
    backup_max_iter: int = 30
    s0: float | None = None
    search_span: float | None = None
    reproject_window: float = 2.0

    def __post_init__(self) -> None:
        for name in ("progress_rate_max", "progress_acceleration_max"):
            positive(f"PathFollowingOptions.{name}", getattr(self, name))
        if not (0 <= self.progress_rate <= self.progress_rate_max):
            raise ConfigError(f"PathFollowingOptions.progress_rate = {self.progress_rate!r}; accepted: "
                              f"0 <= progress_rate <= progress_rate_max = {self.progress_rate_max!r}")
        for name in ("contouring", "lag", "terminal_contouring", "terminal_lag", "progress", "progress_acceleration",
                     "slack_weight", "reproject_window"):
            nonnegative(f"PathFollowingOptions.{name}", getattr(self, name))
        bq = self.backup_qpsol
        if bq is not None and not (isinstance(bq, str) and ca.has_conic(bq)):
            raise ConfigError(f"PathFollowingOptions.backup_qpsol = {self.backup_qpsol!r}; accepted: None or an "
                              "available casadi.conic plugin, e.g. 'proxqp', 'osqp', 'daqp'")
        integer("PathFollowingOptions.backup_max_iter", self.backup_max_iter, minimum=1)
        if self.s0 is not None:
            finite("PathFollowingOptions.s0", self.s0)
        if self.search_span is not None:
            positive("PathFollowingOptions.search_span", self.search_span)
