"""Time-optimal path parameterization (TOPP) with exact friction ellipses.

Problem
-------
Given a `~singletrack.ocp.paths.Path` (arc length ``s``, m), a grid
``0 = s_0 < ... < s_N = L`` and constraints from
`singletrack.ocp.topp.constraints`, find the fastest speed profile.  With
``b = s_dot^2`` and ``a = s_ddot`` (Verscheure et al. 2009; Lipp & Boyd 2014)
the discretized problem is (the same for all three methods)::

    minimize   sum_i 2 D_i / (sqrt(b_i) + sqrt(b_{i+1}))        (lap time)
    subject to b_{i+1} = b_i + 2 D_i a_i,   D_i = s_{i+1} - s_i   (a const. per stage)
               (a_i, b_i) in C_i,   i = 0..N-1;   b_N in the b-caps of C_N
               boundary: b_0 = v0^2, b_N = v1^2, or b_0 = b_N (periodic)

where ``C_i`` is the intersection of the constraint sets at ``s_i``.

Methods
-------
``reachability`` (ours, `singletrack.ocp.topp.reachability`)
    toppra's scheme (Pham & Pham 2018) with the *exact* ellipse, solved in
    closed form per stage: a backward pass over the controllable sets and a
    greedy forward pass.  The only method that accepts the (non-convex)
    power limit.
``socp`` (reference, `singletrack.ocp.topp.socp`)
    The convex program above through cvxpy + Clarabel with exact
    second-order cones.  The power limit is refused.
``toppra`` (peer baseline, `singletrack.ocp.topp.toppra_adapter`)
    toppra 0.6 fed the same constraints as polygons (every ellipse becomes
    its circumscribed or inscribed K-gon, `PolygonOptions`).  Periodic
    boundaries and power limits are refused.

Each method's module docstring gives its details; `solve_topp`
(`singletrack.ocp.topp.solve`) runs one and reports the active constraints
and residuals.  The problem and result types are in
`singletrack.ocp.topp.problem`, the stacked constraint rows the methods
share in `singletrack.ocp.topp.compiled`.

Result
------
All methods return a `TOPPProfile`, a frozen
`~singletrack.ocp.paths.SpeedProfile` in ``s`` (so it plugs into
`~singletrack.ocp.paths.PathTrajectory`): ``v(s) = sqrt(b_i + 2 a_i (s - s_i))``
between grid points.  Its ``status`` is a `singletrack.status.SolveStatus`
(``OPTIMAL``, ``INFEASIBLE`` or ``SOLVER_ERROR``).  A failed or infeasible
solve returns a profile with a failure status; it does not raise.
``infeasible_index`` is the first grid point where feasibility is lost: for a
start speed that cannot be braked in time, the first point where the
maximum-braking profile from it leaves the feasible set (or ``N`` if it
arrives above the end speed); for an end speed that cannot be reached by
accelerating, ``N``; for a stage infeasible even at rest, that stage.  The
``socp`` and ``toppra`` methods only learn that their solver failed; their
``infeasible_index`` comes from the reachability analysis of the same
discretized problem.
"""

from singletrack.ocp.topp.compiled import CompiledStages
from singletrack.ocp.topp.constraints import (
    MU_MAX,
    TIRE_SETS,
    FrictionEllipse,
    FrictionPolygon,
    G,
    GridGeometry,
    LeanLimit,
    LongitudinalLimits,
    MotorcycleLimits,
    PowerLimit,
    SpeedLimit,
    StageData,
    motorcycle_limits,
    point_mass_constraints,
    polygon_shape,
    polygonize,
    road_tire_peaks,
)
from singletrack.ocp.topp.problem import (
    ACTIVE_TOL,
    MAX_STAGES,
    V_MAX,
    MethodOutput,
    PolygonOptions,
    TOPPMethod,
    TOPPProblem,
    TOPPProfile,
    uniform_grid,
)
from singletrack.ocp.topp.solve import solve_topp

__all__ = [
    # problem and result (the former singletrack.ocp.topp module)
    "TOPPMethod", "TOPPProblem", "TOPPProfile", "PolygonOptions", "solve_topp", "uniform_grid", "ACTIVE_TOL",
    "MethodOutput", "CompiledStages",
    # constraint sets (the former singletrack.ocp.topp_constraints module)
    "StageData", "GridGeometry", "FrictionEllipse", "FrictionPolygon", "LongitudinalLimits", "LeanLimit",
    "SpeedLimit", "PowerLimit", "MotorcycleLimits", "motorcycle_limits", "point_mass_constraints", "polygonize",
    "polygon_shape", "G", "MU_MAX", "V_MAX", "MAX_STAGES", "TIRE_SETS",
    "road_tire_peaks",
]
