"""The toppra method of TOPP (the peer baseline): toppra 0.6 on polygonized constraints.

toppra 0.6 (``TOPPRA`` with the seidel solver) fed the same constraints as
polygons: every ellipse becomes its circumscribed (optimistic) or inscribed
(conservative) K-gon (`PolygonOptions`,
`singletrack.ocp.topp.constraints.polygonize`).  Periodic boundaries and
power limits are refused.  toppra is imported when the method runs.
"""

from __future__ import annotations

import numpy as np

from singletrack.errors import ConfigError
from singletrack.ocp.topp.compiled import CompiledStages
from singletrack.ocp.topp.constraints import polygonize
from singletrack.ocp.topp.problem import MethodOutput, PolygonOptions, TOPPProblem
from singletrack.status import SolveStatus

__all__ = ["solve_toppra"]


def solve_toppra(problem: TOPPProblem, polygon: PolygonOptions) -> MethodOutput:
    """toppra 0.6 on the polygonized ``problem`` (module docstring).

    Raises `ConfigError` for periodic boundaries and power limits; an
    uncontrollable problem is returned as `SolveStatus.INFEASIBLE`.
    """
    import toppra
    from toppra.constraint import DiscretizationType, LinearConstraint

    if problem.periodic:
        raise ConfigError("method 'toppra': periodic boundaries are not supported by toppra; use 'reachability'")
    poly = problem.replace_constraints([polygonize(c, polygon.sides, polygon.kind) for c in problem.constraints])
    comp = CompiledStages.of(poly.stages)
    if comp.power.shape[0] or comp.ell_up.shape[0] or comp.ell_lo.shape[0]:
        raise ConfigError("method 'toppra': only linear constraints, polygons, ellipses and caps are supported")
    n = problem.n
    nu, nl = comp.lin_up.shape[0], comp.lin_lo.shape[0]
    m = nu + nl
    # a_i u + b_i x + c_i = v;  F v <= g with F = I, g = 0 (identical): rows a - u1 b - u0 <= 0, -a + l1 b + l0 <= 0
    A_ = np.concatenate([np.ones((nu, n + 1)), -np.ones((nl, n + 1))]).T
    B_ = np.concatenate([-comp.lin_up[:, 1], comp.lin_lo[:, 1]]).T
    C_ = np.concatenate([-comp.lin_up[:, 0], comp.lin_lo[:, 0]]).T
    cap = np.where(np.isfinite(comp.cap), comp.cap, 1e8)
    xbound = np.stack([np.zeros(n + 1), cap], axis=1)

    class _Rows(LinearConstraint):
        def __init__(self):
            super().__init__()
            self.identical = True
            self.discretization_type = DiscretizationType.Collocation

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            return A_, B_, C_, np.eye(m), np.zeros(m), None, xbound

    class _Path(toppra.interpolator.AbstractGeometricPath):
        def __init__(self, length):
            self._interval = np.array([0.0, length])

        def __call__(self, s, order=0):
            return np.zeros((np.size(s), 1))

        @property
        def dof(self):
            return 1

        @property
        def path_interval(self):
            return self._interval

        @property
        def waypoints(self):
            return None

    grid = problem.s.copy()
    grid[-1] = problem.path.length
    algo = toppra.algorithm.TOPPRA([_Rows()], _Path(float(grid[-1])), gridpoints=grid, solver_wrapper="seidel")
    sdd, sd, _ = algo.compute_parameterization(problem.start_speed, problem.end_speed)
    if sd is None or np.isnan(sd).any():
        return MethodOutput.failed(n, SolveStatus.INFEASIBLE, "toppra: not controllable")
    b = np.asarray(sd, dtype=float) ** 2
    a = np.append(np.asarray(sdd, dtype=float), sdd[-1])
    return MethodOutput(b, a, SolveStatus.OPTIMAL, None, "toppra 0.6 seidel")
