"""Nonlinear MPC for trajectory tracking of the Ch.2 motorcycle: `NMPCTracking` (a `Controller`).

The prediction model is a `singletrack.models.motorcycle` (smooth tires for gradient solvers);
the horizon of N intervals of length dt is transcribed by multiple shooting with the OCP layer's
interval scheme (`singletrack.ocp.transcription.build_interval`, RK4) in a
`MultipleShootingProblem`.  The measured state, the reference over the horizon and the previous
control are parameters; each step warm-starts from the previous plan shifted by the true elapsed
time (`RecedingHorizonController`).

Cost: a sum of squares ``J = |r(w, p)|^2`` of weighted residuals (Gauss-Newton structure), per
interval k (times dt)::

    w_pos |p_k - p_ref,k|^2 + w_speed (v_rx,k - |p_ref,k'|)^2 + w_heading (psi_k - psi_ref,k)^2
    + w_roll (phi_b,k - phi_ref,k)^2 + w_roll_rate dphi_b,k^2
    + sum_j w_u,j u_j,k^2 + sum_j w_du,j (u_j,k - u_j,k-1)^2

with ``psi_ref`` the reference's velocity direction and ``phi_ref = atan(a_n / g)`` the
point-mass equilibrium roll of its normal acceleration; terminal terms on position, heading,
roll and roll rate (the motorcycle is unstable in roll, eigenvalue ~ +3.6 1/s).

Constraints: the model's bounds, steering ``|sigma| <= sigma_max``, roll ``|phi_b| <= roll_max``,
steering rate and slip ratios as inputs (`NMPCLimits.actuators`: front brakes only, rear traction,
Remark 2.3), and the camber-equivalent lateral slips ``|lambda_feq|, |lambda_req| <=
lateral_slip_max``; optionally nonnegative normal loads (`MotorcycleNMPC`).

Why the first version fell on the Ch.2 eights (issue 5; bench/nmpc_scenarios.py)
-----------------------------------------------------------------------------
Measured with the earlier ``sqpmethod`` RTI (N = 20, OSQP inside sqpmethod, no slip constraints)
on ``eight-tracking`` (no noise): the plan degenerated within 0.5 s (steering at its bound on every
node, roll rates of 60 rad/s, v_ry ~ 1e7 m/s on the last nodes: full Gauss-Newton steps into the
saturated range of the tires), then OSQP raised "KKT matrix is not quasidefinite" on every step
from t = 0.54 s, the stale fallback plan was applied open loop and the motorcycle fell at 1.1 s.
The full Ipopt NLP did no better (max_iter on every step from t = 0.06 s).  Root cause: the
prediction integrator.  The lateral tire mode is stiff at low speed (eigenvalue about -730/v_rx
1/s, -146 at 5 m/s) and one RK4 step of dt = 0.05 s is unstable for it (spectral radius of the
discrete map 75 at 5 m/s instead of the exact 1.2); at the circle's 12 m/s (-42 1/s) it is stable,
which is why only the circle worked.  With 4 RK4 substeps (`NMPCOptions.substeps`) the same
eight-tracking run completes (bench/nmpc_scenarios.py).  Also added: lateral-slip constraints
(the plan stays in the range where the smooth and the piecewise tires agree), a
Levenberg-Marquardt term on the Gauss-Newton Hessian, a 2 s horizon (N = 40), a terminal heading
term, the QP status check (a QP that does not report success is a failed step) and the converged
initial plan (`NMPCOptions.init_iterations`).  Cost of the fix: an RTI step was then ~50-100 ms at
N = 40 (the QP data, evaluated in CasADi's virtual machine, dominate; code generation of the
monolithic QP-data function produced 127 MB of C and was abandoned): not real time at 50 Hz.
The structured, compiled QP data that made it real time are described in
`singletrack.mpc.nmpc.shooting`.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from singletrack.codegen import rk4_sensitivities
from singletrack.models.core import Model
from singletrack.mpc.nmpc.motorcycle import MotorcycleNMPC
from singletrack.mpc.nmpc.options import NMPCOptions
from singletrack.ocp.paths import require_continuity

__all__ = ["NMPCTracking", "NREF"]

NREF = 5  # reference rows per node: X, Y, speed, heading, equilibrium roll


class NMPCTracking(MotorcycleNMPC):
    """NMPC trajectory tracking (a `Controller`).

    Parameters
    ----------
    model : Model
        Prediction model, `singletrack.models.motorcycle(tire="smooth")` or another motorcycle.
    reference : trajectory
        C^1 (or smoother) reference with ``evaluate(t, order)`` -> ``(order+1, 2)`` (``singletrack.ocp.paths``).
    options : NMPCOptions, optional
    p : array_like, optional
        Prediction-model parameters.
    """

    n_ref = NREF
    # tracking re-initializes from the reference on every failed step once reinit_after is reached
    _reinit_resets_failures = False

    def __init__(self, model: Model, reference, options: NMPCOptions | None = None, p=None) -> None:
        require_continuity(reference, 1, "NMPCTracking")
        self.reference = reference
        super().__init__(model, options, p)

    # ------------------------------------------------------------------ problem
    def _dynamics(self) -> ca.Function:
        x, u = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu)
        return ca.Function("F", [x, u], [self._model_interval(x, u)])

    def _dynamics_jacobian(self) -> ca.Function | None:
        """`_dynamics` with its Jacobians, ``(x, u) -> (x_next, A, B)``, by RK4 forward sensitivities.

        None where a subclass overrides `_dynamics` (its map is then differentiated by AD).
        """
        if type(self)._dynamics is not NMPCTracking._dynamics:
            return None
        o = self.options
        return rk4_sensitivities(self.model.f, self.p, o.dt, o.substeps, name="nmpc_rk4_sens")

    def _state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """State bounds of nodes 1..N: the model's, with the steering and roll bounds, shape (nx,) each."""
        return self._model_state_bounds(roll=True)

    def _bounds(self):
        return (*self._state_bounds(), self._u_lower, self._u_upper)

    def _path_constraints(self, k, xk, uk):
        return self._constraint_rows(k, xk, uk)

    def _stage_residuals(self, k, x, u, ref):
        ix, wt = self._ix, self.options.weights
        sq = math.sqrt(self.options.dt)  # stage terms integrate over dt
        return [sq * math.sqrt(wt.position) * (x[[ix["X"], ix["Y"]]] - ref[0:2]),
                sq * math.sqrt(wt.speed) * (x[ix["v_rx"]] - ref[2]),
                sq * math.sqrt(wt.heading) * (x[ix["psi"]] - ref[3]),
                sq * math.sqrt(wt.roll) * (x[ix["phi_b"]] - ref[4]),
                sq * math.sqrt(wt.roll_rate) * x[ix["dphi_b"]]]

    def _terminal_residuals(self, x, ref):
        ix, wt = self._ix, self.options.weights
        return [math.sqrt(wt.terminal_position) * (x[[ix["X"], ix["Y"]]] - ref[0:2]),
                math.sqrt(wt.terminal_heading) * (x[ix["psi"]] - ref[3]),
                math.sqrt(wt.terminal_roll) * (x[ix["phi_b"]] - ref[4]),
                math.sqrt(wt.terminal_roll_rate) * x[ix["dphi_b"]]]

    # ------------------------------------------------------------------ reference and plans
    def _reference(self, t: float, psi: float) -> np.ndarray:
        """Reference rows over the horizon, shape ``(NREF, N+1)``: X, Y (m), speed (m/s), heading (rad), roll (rad).

        The heading is unwrapped to the branch nearest the measured ``psi``; the roll is the
        point-mass equilibrium ``atan(a_n / g)`` of the reference's normal acceleration ``a_n``
        (positive to the left, like ``phi_b``; cf. (2.54) with the frame terms dropped), used
        only as a cost target.
        """
        o = self.options
        ts = t + o.dt * np.arange(o.horizon + 1)
        d = np.asarray(self.reference.evaluate(ts, 2), dtype=float)  # (3, N+1, 2)
        vel, acc = d[1], d[2]
        speed = np.hypot(vel[:, 0], vel[:, 1])
        heading = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
        heading += 2 * np.pi * np.round((psi - heading[0]) / (2 * np.pi))
        a_n = (vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]) / np.maximum(speed, 1e-6)
        roll = np.arctan(a_n / self._g)
        return np.vstack([d[0, :, 0], d[0, :, 1], speed, heading, roll])

    def _parameters(self, t: float, x: np.ndarray) -> np.ndarray:
        """The problem's parameters at time ``t`` (s) for measured state ``x`` (nx,): ``(x, reference, u_prev)``."""
        ref = self._reference(t, float(x[self._ix["psi"]]))
        self._ref_now = ref[:, 0]
        return self._pack(x, ref)

    def _problem_parameters(self, t, x, w):
        return self._parameters(t, x)

    def _fresh_plan(self, t, x, stale=None):
        """The measured state carried along the reference: position, heading, roll and speed from the reference."""
        ref = self._reference(t, float(x[self._ix["psi"]]))
        Xs = self._states_along(x, ref[0], ref[1], ref[3], ref[4], ref[2])
        return self._plan_from(Xs, np.tile(self._u_prev, (self.options.horizon, 1)), x)

    def _finish_step(self, t, x, node0, stats):
        ref = self._ref_now
        return self._reference_info(x, ref[0], ref[1])
