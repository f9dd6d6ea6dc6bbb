"""The launch reference: a launch OCP from walking pace, then the flying lap it joins (issue 19, part 3).

`LaunchLapReference` is an `OCPLapReference` (so `LapTrackingNMPC` tracks it unchanged) whose
states and inputs are, for ``0 <= t < T`` (``T`` the launch OCP's final time), those of the launch
(`singletrack.ocp.maneuvers.launch`: 0.1 m/s upright at (0, 40) -> the lap's state at
``tau_join``), and after it the flying lap's, shifted so that the lap's time ``t_join`` (where it
passes ``tau_join``) falls at ``T``: ``lap(t - T + t_join)``, periodic from there.  The join is
continuous in every state (the launch OCP's terminal condition); the inputs jump from the
launch's last interval to the lap's.
"""

from __future__ import annotations

import numpy as np

from singletrack._validate import instance_of, nonnegative
from singletrack.models.core import Model
from singletrack.mpc.lap_tracking import OCPLapReference

__all__ = ["LaunchLapReference", "lap_time_at_tau"]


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
