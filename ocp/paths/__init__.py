"""Reference geometry (paths in arc length) and time-parameterized references.

Two kinds of objects, kept apart as in toppra:

* A **path** (`Path`) is pure geometry, parameterized by its arc length
  ``s`` (m) on ``[0, length]``.  Closed paths wrap: any real ``s`` is accepted
  and ``position(s + length) == position(s)``.  A path gives positions, the
  derivatives of the position with respect to ``s`` up to 4th order, the
  heading, the signed curvature and its derivatives.
* A **trajectory** (`Trajectory`) is a time-parameterized reference
  ``(X_d(t), Y_d(t))`` with its time derivatives up to 4th order (position,
  velocity, acceleration, jerk, snap): what the dissertation's EIC tracking
  controller consumes (eq. 2.50 uses ``X_d^{(3)}``; the dynamic inversion of
  App. C needs ``C^4``, Sec. 2.5.2 and its footnote 5).  `PathTrajectory`
  puts a path and a `SpeedProfile` together; `LissajousTrajectory` is the
  analytic family of eqs. (2.66)-(2.67).

Axes and signs (SAE, as the rest of the toolbox)
------------------------------------------------
X points forward, Y to the **right**, z down; a positive yaw angle turns to the
right.  The heading of a path is ``psi = atan2(dY/ds, dX/ds)`` (rad), reported
*unwrapped*: it is a continuous function of ``s``, and on a closed path
``heading(s + length) = heading(s) + turning`` with ``turning`` the total
turning of one lap (a multiple of 2 pi; 0 for an "8").  The curvature is
``kappa = d psi / ds`` (1/m): **positive curvature is a right turn** (the path
bends toward +Y, the side the unit normal ``n = (-sin psi, cos psi)`` points
to).  Plotted with X to the right and Y up, as the dissertation's figures do,
a right turn appears counter-clockwise.

Smoothness
----------
Every path and trajectory reports ``continuity``, its C^k class (position as a
function of ``s`` or ``t``), with `ANALYTIC` (99) for analytic ones.  A
`PathTrajectory` has ``continuity = min(path.continuity, speed.continuity + 1)``
because ``s(t)`` is one class smoother than ``v``.  `require_continuity` is the
check controllers call: the EIC needs C^4, so a `Polyline` (C^0) or a
`PiecewiseLinearSpeed` (C^0 speed, so a C^1 reference) is refused.

Accuracy and speed
------------------
All tables are built once, at construction.  Arc-length integrals use
Gauss-Legendre quadrature or exact power series on short panels (relative
error ~1e-15); the inverse maps (``s -> tau`` for `ParametricPath`,
``t -> s`` for `PathTrajectory`) are solved by Newton's method.  Every
derivative is exact for the function evaluated (chain rule and Faa di Bruno's
formula from analytic derivatives), so a finite difference of one order
reproduces the next.  A scalar ``PathTrajectory.evaluate(t)`` on a
`ClothoidSplinePath` costs some 35 microseconds (one point is evaluated in
Python scalars, arrays without Python loops over points; ``bench/fig_paths.py``
times it).  Internally positions are complex numbers ``X + iY``.

Modules
-------
`calculus`
    ``ANALYTIC``, ``MAX_ORDER``, `require_continuity`; the exact derivative
    rules (Faa di Bruno, Frenet, chain rule of ``s(t)``) and the piecewise
    polynomials and quadrature tables the others share.
`curves`
    The `Path` interface; `CirclePath`, `ParametricPath`, `Polyline`.
`clothoid`
    `ClothoidSplinePath` from `Straight` and `Arc` primitives with smoothstep
    curvature transitions (`smoothstep_coefficients`).
`speed`
    `SpeedProfile` and its kinds.
`trajectory`
    `Trajectory`, `LissajousTrajectory`, `PathTrajectory`.
`waypoints`
    `path_from_csv`: a C^4 quintic spline through a CSV of x, y waypoints (``--path-file``).
`waypoint_curve`
    `WaypointCurve`: that spline also as CasADi expressions (the lap OCPs' ``--path-file``).
`catalog`
    The dissertation's courses (`circle_trajectory`, the "8"s of (2.66)-(2.67),
    `general_trajectory`, `eight_25m_trajectory`).
"""

from singletrack.ocp.paths.calculus import ANALYTIC, MAX_ORDER, require_continuity
from singletrack.ocp.paths.catalog import (
    GENERAL_HALF_LAYOUT,
    agile_eight_2_67,
    circle_trajectory,
    eight_2_66,
    eight_25m_path,
    eight_25m_trajectory,
    general_path,
    general_trajectory,
)
from singletrack.ocp.paths.clothoid import Arc, ClothoidSplinePath, Straight, smoothstep_coefficients
from singletrack.ocp.paths.curves import CirclePath, ParametricPath, Path, Polyline
from singletrack.ocp.paths.speed import (
    ConstantSpeed,
    CurvatureSpeedProfile,
    HarmonicSpeed,
    PiecewiseLinearSpeed,
    SpeedProfile,
    SplineSpeed,
)
from singletrack.ocp.paths.trajectory import LissajousTrajectory, PathTrajectory, Trajectory
from singletrack.ocp.paths.waypoint_curve import WaypointCurve
from singletrack.ocp.paths.waypoints import path_from_csv, read_waypoints

__all__ = [
    "ANALYTIC",
    "MAX_ORDER",
    "Path",
    "CirclePath",
    "ParametricPath",
    "Straight",
    "Arc",
    "ClothoidSplinePath",
    "Polyline",
    "SpeedProfile",
    "ConstantSpeed",
    "PiecewiseLinearSpeed",
    "SplineSpeed",
    "HarmonicSpeed",
    "CurvatureSpeedProfile",
    "Trajectory",
    "LissajousTrajectory",
    "PathTrajectory",
    "require_continuity",
    "smoothstep_coefficients",
    "circle_trajectory",
    "eight_2_66",
    "agile_eight_2_67",
    "GENERAL_HALF_LAYOUT",
    "general_path",
    "general_trajectory",
    "eight_25m_path",
    "eight_25m_trajectory",
    "path_from_csv",
    "read_waypoints",
    "WaypointCurve",
]
