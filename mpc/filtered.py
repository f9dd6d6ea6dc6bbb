"""State filtering in front of a controller: `FilteredController` and the `ModelStateFilter` EKF.

Why (issue 5, robustness case ``noise-x3``)
-------------------------------------------
`singletrack.mpc.nmpc.NMPCTracking` takes the measured state as node 0 of its plan, so every
sample of the §2.6.3 white noise (yaw 0.6 deg, roll 0.3 deg, velocities 0.02 m/s; three times
that in the robustness case) is a new initial condition the plan reacts to.  The steering-rate
and slip-ratio commands then jitter from sample to sample.  The measurements are much more
informative together with the model than one at a time: roll is the integral of the noise-free
roll rate, yaw that of a yaw rate fixed by the noise-free steering and the speed, and the lateral
velocity is a fast (stiff) mode close to its quasi-static value.  A Kalman filter over the
controller's own prediction model therefore removes most of the noise at little lag.

`ModelStateFilter` is that filter: an extended Kalman filter (the algebra of (5.21a)-(5.21f), as
`singletrack.mpc.estimation.DiscreteEKF`) whose measurement is the full noisy state vector
(``H = I``, the simulator's `Measurement`), whose time update is the model integrated over the
control period with the control actually applied (``Measurement.u_prev``: after the actuator
limits), by RK4 with its Jacobian by forward sensitivities
(`singletrack.codegen.rk4_sensitivities`, the NMPC's scheme).  Channels without noise
(positions, roll rate, steering) get a tiny measurement variance, so the filter returns them
essentially as measured.  `DiscreteEKF` itself is not used because its measurements must be
model outputs, and the motorcycle's outputs do not include its states.

`FilteredController` wraps any `Controller` and hands it the filtered state in place of the
measurement.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from singletrack._validate import integer, named_pairs, nonnegative, positive
from singletrack.errors import ConfigError, ModelError
from singletrack.models.core import Model

__all__ = ["StateFilterOptions", "ModelStateFilter", "FilteredController", "DEFAULT_PROCESS_STD"]

#: Default process-noise intensities, state name -> std of the model's rate error (state unit per s).
#: Sized from the model mismatch the filter must absorb (smooth prediction tire vs the piecewise or
#: coupled plant tire, +-20 % mass, h_b, stiffness): yaw- and roll-rate errors of a few 0.01 rad/s,
#: longitudinal and lateral acceleration errors of a fraction of 1 m/s^2 (20 % of the eights'
#: ~3 m/s^2 lateral acceleration is 0.6 m/s^2).  Other states use `StateFilterOptions.default_process_std`.
DEFAULT_PROCESS_STD = (("psi", 0.05), ("phi_b", 0.05), ("v_rx", 0.5), ("v_ry", 1.0))


@dataclass(frozen=True)
class StateFilterOptions:
    """Options of `ModelStateFilter`.

    Attributes
    ----------
    period : float
        Sampling period of the filter (the control period), s.
    substeps : int
        RK4 steps per period.  The lateral tire mode has the eigenvalue ~ -730/v_rx 1/s
        (`singletrack.mpc.nmpc.options.NMPCOptions.substeps`); RK4 is stable for ``|lambda| h < 2.78``, so
        4 steps of 5 ms are stable above ~1.3 m/s.
    process_std : tuple of (str, float) or None
        Std of the rate error of these states, state unit per s (a mapping is accepted; stored as
        pairs sorted by name); the per-step process covariance is
        ``Q = diag((q_i * period)^2)`` (a rate error held over one period).  None:
        `DEFAULT_PROCESS_STD` for those of its states the model has (motorcycle names); an explicit
        tuple must name states of the model.
    default_process_std : float
        ``q_i`` of the states not in ``process_std`` (unit per s).
    exact_std : float
        Measurement std given to the channels without measurement noise (unit of the state);
        small, so that those channels pass through, but positive so that ``P + R`` stays regular.
    """

    period: float = 0.02
    substeps: int = 4
    process_std: tuple[tuple[str, float], ...] | None = None
    default_process_std: float = 1.0
    exact_std: float = 1e-6

    def __post_init__(self) -> None:
        positive("StateFilterOptions.period", self.period, unit="s")
        integer("StateFilterOptions.substeps", self.substeps, minimum=1)
        for name in ("default_process_std", "exact_std"):
            positive(f"StateFilterOptions.{name}", getattr(self, name))
        if self.process_std is not None:
            try:
                raw = dict(self.process_std)  # a mapping or (name, std) pairs
            except (TypeError, ValueError):
                raise ConfigError(f"StateFilterOptions.process_std = {self.process_std!r}; "
                                  "accepted: pairs (name, std)") from None
            object.__setattr__(self, "process_std", named_pairs(
                "StateFilterOptions.process_std", raw, (), accepted_value="finite > 0",
                check=lambda v: math.isfinite(v) and v > 0))


class ModelStateFilter:
    """EKF over a continuous model with the full state measured (``H = I``).

    Per sample ``k`` (period ``T``): time update ``x^- = F(x^+_{k-1}, u_{k-1})`` (RK4 over ``T``),
    ``P^- = A P^+ A^T + Q`` with ``A = dF/dx``; measurement update with ``y_k`` (noisy state, shape
    (n_x,)): ``S = P^- + R``, ``K = P^- S^-1``, ``x^+ = x^- + K (y_k - x^-)``, Joseph form
    ``P^+ = (I - K) P^- (I - K)^T + K R K^T`` ((5.21c)-(5.21f) with ``H = I``).

    Parameters
    ----------
    model : Model
        Continuous model ``xdot = f(x, u, p)`` (the controller's prediction model).
    measurement_std : Mapping[str, float]
        Std of the measurement noise per state name (state units); the others are treated as
        exact (`StateFilterOptions.exact_std`).  Non-state names (outputs) are ignored.
    options : StateFilterOptions, optional
    p : array_like, shape (n_p,), optional
        Model parameters; the model's defaults if omitted.
    """

    def __init__(self, model: Model, measurement_std: Mapping[str, float],
                 options: StateFilterOptions | None = None, p=None) -> None:
        from singletrack.codegen import rk4_sensitivities

        if not isinstance(model, Model):
            raise ConfigError(f"ModelStateFilter: model of type {type(model).__name__}; accepted: singletrack Model")
        self.model = model
        self.options = o = options or StateFilterOptions()
        names = list(model.state_names)
        process = (tuple((k, v) for k, v in DEFAULT_PROCESS_STD if k in names) if o.process_std is None
                   else o.process_std)
        unknown = [k for k, _ in process if k not in names]
        if unknown:
            raise ConfigError(f"StateFilterOptions.process_std names {unknown}; accepted: {names}")
        std = np.full(model.nx, o.exact_std)
        for k, v in dict(measurement_std).items():
            if k in names:
                v = nonnegative(f"ModelStateFilter.measurement_std[{k!r}]", v)
                std[names.index(k)] = max(v, o.exact_std)
        self.R = np.diag(std ** 2)
        q = np.full(model.nx, o.default_process_std)
        for k, v in process:
            q[names.index(k)] = v
        self.Q = np.diag((q * o.period) ** 2)
        self.p = np.asarray(model.p_default if p is None else p, dtype=float).reshape(-1)
        if self.p.size != model.n_p:
            raise ConfigError(f"ModelStateFilter: p has {self.p.size} entries, expected {model.n_p}")
        self._map = rk4_sensitivities(model.f, self.p, o.period, int(o.substeps), name="state_filter_rk4")
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self._t: float | None = None

    def reset(self, t0: float, x0, P0=None) -> None:
        """Prior ``x(t0) ~ N(x0, P0)``; ``P0`` defaults to ``R`` (shape (n_x, n_x))."""
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.size != self.model.nx or not np.all(np.isfinite(x0)):
            raise ConfigError(f"ModelStateFilter.reset: x0 of shape {x0.shape}; accepted: finite ({self.model.nx},)")
        self.x = x0.copy()
        self.P = self.R.copy() if P0 is None else np.asarray(P0, dtype=float).reshape(self.model.nx, self.model.nx)
        self._t = None  # the first update uses the prior as x^- (no time update)

    def update(self, t: float, y, u_prev) -> tuple[np.ndarray, float]:
        """Filter the noisy state ``y`` (n_x,) sampled at ``t`` (s); ``u_prev`` (n_u,) was held since the last sample.

        Returns
        -------
        x : numpy.ndarray, shape (n_x,)
            Filtered state.
        nis : float
            Normalized innovation squared ``nu^T S^-1 nu`` (chi^2 with n_x dof when the filter is consistent).

        Raises
        ------
        ModelError
            Before `reset`, or when the time update returns a non-finite state.
        """
        if self.x is None:
            raise ModelError("ModelStateFilter: call reset(t0, x0) first")
        y = np.asarray(y, dtype=float).reshape(-1)
        if self._t is not None:
            n = max(int(round((float(t) - self._t) / self.options.period)), 0)  # periods elapsed
            u = np.asarray(u_prev, dtype=float).reshape(-1)
            for _ in range(n):
                xn, A, _B = self._map(self.x, u)
                A = np.array(A)
                self.x = np.array(xn).ravel()
                self.P = A @ self.P @ A.T + self.Q
            if not np.all(np.isfinite(self.x)):
                raise ModelError(f"ModelStateFilter: non-finite prediction at t = {t:g} s")
        self._t = float(t)
        P, R = 0.5 * (self.P + self.P.T), self.R
        S = P + R
        K = np.linalg.solve(S, P).T  # P S^-1 (P, S symmetric)
        nu = y - self.x
        self.x = self.x + K @ nu
        I_K = np.eye(self.model.nx) - K
        self.P = I_K @ P @ I_K.T + K @ R @ K.T
        return self.x.copy(), float(nu @ np.linalg.solve(S, nu))


class FilteredController:
    """A `Controller` that feeds another controller the filtered state instead of the measurement.

    Parameters
    ----------
    controller : Controller
        Receives ``step(t, x_hat)`` with ``x_hat`` a plain state vector (n_x,): it must accept one
        (every controller that calls ``numpy.asarray(y)`` does, `singletrack.mpc.controller`).
    estimator : ModelStateFilter
        Anything with ``reset(t0, x0)`` and ``update(t, y, u_prev) -> (x_hat, nis)``.

    Notes
    -----
    ``info`` is the wrapped controller's, plus ``filter_nis`` (the innovation statistic) and
    ``filter_correction`` (``|x_hat - y|`` in the max norm, mixed units: a diagnostic).
    """

    def __init__(self, controller, estimator) -> None:
        for name in ("reset", "step"):
            if not callable(getattr(controller, name, None)):
                raise ConfigError(f"FilteredController: controller {type(controller).__name__} has no {name}()")
        for name in ("reset", "update"):
            if not callable(getattr(estimator, name, None)):
                raise ConfigError(f"FilteredController: estimator {type(estimator).__name__} has no {name}()")
        self.controller, self.estimator = controller, estimator
        self._u_prev: np.ndarray | None = None

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Reset the estimator (prior ``x0``) and the controller."""
        self.estimator.reset(t0, x0)
        self.controller.reset(t0, x0)
        self._u_prev = None

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        """Filter ``y`` (a `Measurement` or a state vector) and call the wrapped controller."""
        y_x = np.asarray(y, dtype=float).reshape(-1)
        u_prev = getattr(y, "u_prev", None)  # applied control (after actuator limits), if the simulator says
        if u_prev is None:
            u_prev = self._u_prev if self._u_prev is not None else np.zeros(self.estimator.model.nu)
        x_hat, nis = self.estimator.update(t, y_x, u_prev)
        u, info = self.controller.step(t, x_hat)
        self._u_prev = np.asarray(u, dtype=float).copy()
        info = dict(info)
        info["filter_nis"] = nis
        info["filter_correction"] = float(np.max(np.abs(x_hat - y_x)))
        return u, info
