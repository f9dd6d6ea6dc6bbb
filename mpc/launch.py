"""The launch reference: a launch OCP from walking pace, then the flying lap it joins (issue 19, part 3).

`LaunchLapReference` is an `OCPLapReference` (so `LapTrackingNMPC` tracks it unchanged) whose
states and inputs are, for ``0 <= t < T`` (``T`` the launch OCP's final time), those of the launch
(`singletrack.ocp.maneuvers.launch`: 0.1 m/s upright at (0, 40) -> the lap's state at
``tau_join``), and after it the flying lap's, shifted so that the lap's time ``t_join`` (where it
passes ``tau_join``) falls at ``T``: ``lap(t - T + t_join)``, periodic from there.  The join is
continuous in every state (the launch OCP's terminal condition); the inputs jump from the
launch's last interval to the lap's.

The prediction at walking pace
------------------------------
The lateral tire mode of the Ch.2 motorcycle is stiff at low speed: its eigenvalue is about
``-730 / sqrt(v^2 + v_eps^2)`` 1/s (`NMPCOptions.substeps`), measured -857 1/s at the launch's
start (0.1 m/s, the OCP's first input), -391 at 1 m/s, -131 at 3.3 m/s.  RK4 is stable on the
negative real axis for ``|lambda| h <= 2.785``; the comparison's prediction (dt 0.05 s, 4 RK4
substeps, h = 12.5 ms) has ``|lambda| h = 10.7`` at the start, so the predicted lateral slip
diverges, the first QPs fail (no noise: "maximum iterations reached" three times, the fallback
holds the OCP's input) or return a step that lifts the front wheel (with the Sec. 2.6.3 noise:
``omega_sigma`` 0.21 1/s, ``lambda_rs`` -0.087 against the OCP's 0.003, -0.065, and -1540 N at
t = 0).  `stable_rk4_substeps` picks the substeps that make the prediction stable at the start.
"""

from __future__ import annotations

import numpy as np

from singletrack._validate import instance_of, nonnegative, positive
from singletrack.models.core import Model
from singletrack.mpc.lap_tracking import OCPLapReference

__all__ = ["LaunchLapReference", "lap_time_at_tau", "stable_rk4_substeps", "RK4_STABILITY_FRACTION"]

#: RK4's stability interval on the negative real axis is |lambda| h <= 2.785; the substeps put the
#: stiffest eigenvalue at 3/4 of it: the prediction passes through states other than the one evaluated
#: (the noisy measured state, the plan), and at the boundary itself the mode is barely damped (the
#: minimum, 16 substeps at the launch's start, gives |lambda| h = 2.68 and an RK4 factor 0.85 per
#: step where the exact one is 0.07; at 3/4, 21 substeps, 2.04 and 0.35, exact 0.13).
RK4_STABILITY_FRACTION = 0.75
RK4_REAL_STABILITY = 2.785


def stable_rk4_substeps(model: Model, x, u, dt: float, p=None, fraction: float = RK4_STABILITY_FRACTION) -> int:
    """RK4 substeps of an interval ``dt`` (s) that keep ``model`` stable at the state ``x`` and input ``u``.

    ``ceil(dt max|eig(df/dx)| / (fraction 2.785))``: the stiffest eigenvalue of the Jacobian at
    ``fraction`` of RK4's real stability interval (the stiff mode is real: the lateral tire mode).
    ``x`` shape (nx,), ``u`` shape (nu,) in the model's order; ``p`` the parameters (default the model's).
    """
    import casadi as ca

    positive("stable_rk4_substeps.dt", dt, unit="s")
    p = model.p_default if p is None else p
    xs = ca.SX.sym("x", model.nx)
    A = np.asarray(ca.Function("A", [xs], [ca.jacobian(model.f(xs, ca.DM(u), p), xs)])(x), dtype=float)
    lam = float(np.max(np.abs(np.linalg.eigvals(A))))
    return max(1, int(np.ceil(float(dt) * lam / (fraction * RK4_REAL_STABILITY))))


def lap_time_at_tau(lap: OCPLapReference, tau: float) -> float:
    """The lap's time (s from its start) where its path parameter passes ``tau`` (``tau`` increases)."""
    it = lap.state_names.index("tau")
    return float(np.interp(float(tau), lap.x_dense[:, it], lap.t_dense))


class LaunchLapReference(OCPLapReference):
    """The launch OCP's ``(t, x, u)``, then ``lap`` from ``t_join`` on.

    Parameters
    ----------
    t, x, u, state_names, control_names : as `OCPLapReference`
        The launch OCP's result (the augmented motorcycle's states and controls).
    lap : OCPLapReference
        The flying lap joined at the launch's end.
    t_join : float
        The lap's time at the join, s (`lap_time_at_tau` of the launch's final ``tau``).
    model : Model, optional
        As `OCPLapReference`: the launch's states between its nodes are integrated on it.

    Notes
    -----
    ``period`` is the standing lap, ``T + lap.period - t_join``: the time from the launch to the
    first return to the start line.  ``launch_time`` is ``T``.
    """

    def __init__(self, t, x, u, state_names, control_names, lap: OCPLapReference, t_join: float,
                 model: Model | None = None, dense_dt: float = 0.01) -> None:
        instance_of("LaunchLapReference.lap", lap, OCPLapReference)
        nonnegative("LaunchLapReference.t_join", t_join, unit="s")
        super().__init__(t, x, u, state_names, control_names, model, dense_dt)
        self.lap, self.t_join = lap, float(t_join)
        self.launch_time = float(self.period)
        self.period = self.launch_time + lap.period - self.t_join
        self._lap_cols = [lap.state_names.index(n) for n in self.state_names]
        self._lap_ucols = [lap.control_names.index(n) for n in self.control_names]

    def _split(self, times):
        tt = np.atleast_1d(np.asarray(times, dtype=float))
        return tt, tt < self.launch_time

    def states(self, times) -> np.ndarray:
        tt, early = self._split(times)
        out = np.empty((tt.size, len(self.state_names)))
        if early.any():
            te = np.maximum(tt[early], 0.0)
            out[early] = np.column_stack([np.interp(te, self.t_dense, self.x_dense[:, j])
                                          for j in range(self.x_dense.shape[1])])
        if (~early).any():
            out[~early] = self.lap.states(tt[~early] - self.launch_time + self.t_join)[:, self._lap_cols]
        return out

    def controls(self, times) -> np.ndarray:
        tt, early = self._split(times)
        out = np.empty((tt.size, len(self.control_names)))
        if early.any():
            te = np.maximum(tt[early], 0.0)
            k = np.clip(np.searchsorted(self.t_nodes, te, side="right") - 1, 0, self.u_nodes.shape[0] - 1)
            out[early] = self.u_nodes[k]
        if (~early).any():
            out[~early] = self.lap.controls(tt[~early] - self.launch_time + self.t_join)[:, self._lap_ucols]
        return out
