"""A waypoint spline as a reference curve of the OCPs: the numeric path and the same spline in CasADi.

The lap OCPs (`singletrack.ocp.maneuvers.laps`) take their curve ``P(tau)`` as CasADi
expressions of the curve parameter: the spatial model (`singletrack.ocp.spatial`)
differentiates ``P`` twice for the tangent and the curvature, and the NLP's exact Hessian
differentiates those twice more.  `WaypointCurve` gives the quintic B-spline of
`singletrack.ocp.paths.waypoints.fit_waypoints` (C^4, periodic when the file is closed) in
both forms, from one fit:

* ``path()``: the `ParametricPath` of `path_from_csv` (arc length, heading, curvature;
  ``tau_of_s`` maps arc length to the spline parameter), for guesses and figures;
* ``symbolic(tau)``: ``(X, Y)`` as SX expressions, exact to rounding: the spline written as
  the piecewise polynomial it is.

Symbolic form
-------------
Between consecutive distinct knots ``b_i < b_{i+1}`` (width ``w_i``) the spline is a
quintic, written in the local variable ``xi = (u - b_i) / w_i`` (well conditioned) with
coefficients ``c_im = P^(m)(b_i) w_i^m / m!`` (its Taylor expansion at ``b_i``, exact for a
polynomial; scipy evaluates knot values from the right, i.e. on piece ``i``).  The piece
data are selected by step sums, ``c(u) = c_0 + sum_i (c_i - c_{i-1}) [u >= b_i]``, so an
evaluation costs ``O(pieces)`` additions but its derivatives in ``u`` flow only through
``xi``: a step has derivative 0 and CasADi drops the zero terms.  A closed curve wraps
``u = tau - T floor(tau / T)`` (``T`` the period; ``floor`` has derivative 0), so any
``tau`` is accepted; an open one uses its end pieces beyond ``[0, T]``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from singletrack.ocp.paths.curves import ParametricPath
from singletrack.ocp.paths.waypoints import fit_waypoints, path_from_csv

__all__ = ["WaypointCurve"]

#: Polynomial degree of the waypoint spline (`fit_waypoints`).
_DEGREE = 5


@dataclass(frozen=True, eq=False)
class WaypointCurve:
    """The waypoint spline of ``file`` (module docstring), numeric and symbolic.

    Parameters
    ----------
    file : path
        CSV of x, y waypoints in m (`singletrack.ocp.paths.waypoints.read_waypoints`;
        every check of that reader applies, each a `ConfigError` naming the file and row).

    Attributes
    ----------
    closed : bool
        The file's last row repeats its first.
    period : float
        Parameter range ``[0, period]`` of the spline: the chord length of the waypoint
        polygon, m (the arc length is a little longer).
    breaks : numpy.ndarray, shape (n + 1,)
        Distinct knots in ``[0, period]``, m.
    coefficients : numpy.ndarray, shape (n, 6, 2)
        ``c[i, m]``: coefficient of ``xi^m`` of piece ``i`` for (X, Y), m.
    """

    file: str | os.PathLike
    closed: bool = field(init=False)
    period: float = field(init=False)
    breaks: np.ndarray = field(init=False, repr=False)
    coefficients: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        spline, closed, period = fit_waypoints(self.file)
        t = np.asarray(spline.t, dtype=float)
        br = np.unique(np.concatenate([[0.0, period], t[(t > 0.0) & (t < period)]]))
        w = np.diff(br)
        c = np.empty((w.size, _DEGREE + 1, 2))
        for m in range(_DEGREE + 1):
            c[:, m, :] = spline(br[:-1], nu=m) * (w[:, None] ** m / math.factorial(m))
        for a in (br, c):
            a.setflags(write=False)
        object.__setattr__(self, "closed", bool(closed))
        object.__setattr__(self, "period", float(period))
        object.__setattr__(self, "breaks", br)
        object.__setattr__(self, "coefficients", c)
        object.__setattr__(self, "_path", None)

    def path(self) -> ParametricPath:
        """The same spline as a `ParametricPath` in arc length (`path_from_csv`; built once)."""
        if self._path is None:
            object.__setattr__(self, "_path", path_from_csv(self.file))
        return self._path

    def derivatives_sym(self, tau, order: int = 1) -> list[tuple]:
        """``[(X, Y), (dX/dtau, dY/dtau), ...]`` up to ``order`` (0..5) as CasADi expressions of ``tau``.

        Parameters
        ----------
        tau : casadi.SX or casadi.MX, scalar
            Curve parameter, m (chord length).
        order : int
            Highest derivative.

        Returns
        -------
        list of (X, Y)
            Position (m) and its ``tau``-derivatives (1, 1/m, ...).
        """
        br, c = self.breaks, self.coefficients
        u = tau - self.period * ca.floor(tau / self.period) if self.closed else tau
        steps = [u >= b for b in br[1:-1]]

        def select(values):
            out = values[0]
            for j, step in enumerate(steps):
                d = float(values[j + 1] - values[j])
                if d != 0.0:
                    out = out + d * step
            return out

        inv_w = 1.0 / np.diff(br)
        xi = (u - select(br[:-1])) * select(inv_w)
        rate = select(inv_w)
        out = []
        for axis in range(2):
            coef = [select(c[:, m, axis]) for m in range(_DEGREE + 1)]
            rows = []
            for k in range(order + 1):
                # k-th derivative in xi: sum_m m!/(m-k)! c_m xi^(m-k), then (d xi/du)^k = rate^k
                val = 0.0
                for m in range(_DEGREE, k - 1, -1):
                    val = val * xi + coef[m] * (math.factorial(m) / math.factorial(m - k))
                rows.append(val * rate**k if k else val)
            out.append(rows)
        return [(out[0][k], out[1][k]) for k in range(order + 1)]

    def symbolic(self, tau) -> tuple:
        """``(X(tau), Y(tau))``, m, as CasADi expressions of the scalar ``tau`` (`derivatives_sym`)."""
        return self.derivatives_sym(tau, 0)[0]

    def point_tangent_sym(self, tau) -> tuple:
        """``(X, Y, t_x, t_y)``: the point (m) and the unit tangent at ``tau``, CasADi expressions."""
        (X, Y), (dX, dY) = self.derivatives_sym(tau, 1)
        n = ca.sqrt(dX**2 + dY**2)
        return X, Y, dX / n, dY / n
