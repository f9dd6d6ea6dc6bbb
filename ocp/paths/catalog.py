"""The dissertation's reference courses: circles, the "8"s of eqs. (2.66)-(2.67), and Sec. 2.5.3's courses.

Sec. 2.5.3 shows its two tracking courses in figures only (the "general
motorcycle trajectory", Figs. 2.7-2.9, and the 25 m "8", Figs. 2.10-2.11);
`general_trajectory` and `eight_25m_trajectory` re-design them from what the
text says, and each docstring separates what the dissertation gives from
what we chose.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize

from singletrack._validate import integer, positive
from singletrack.errors import ConfigError
from singletrack.ocp.paths.calculus import _TWO_PI
from singletrack.ocp.paths.clothoid import Arc, ClothoidSplinePath, Primitive, Straight
from singletrack.ocp.paths.curves import CirclePath, _direction
from singletrack.ocp.paths.speed import ConstantSpeed, CurvatureSpeedProfile, HarmonicSpeed
from singletrack.ocp.paths.trajectory import LissajousTrajectory, PathTrajectory

__all__ = ["circle_trajectory", "eight_2_66", "agile_eight_2_67", "GENERAL_HALF_LAYOUT", "general_path",
           "general_trajectory", "eight_25m_path", "eight_25m_trajectory"]


def circle_trajectory(radius: float, speed: float, direction: int = 1) -> PathTrajectory:
    """Circle of ``radius`` (m) at constant ``speed`` (m/s), from the origin heading +X.

    ``direction = +1`` turns right (SAE; center ``(0, radius)``), -1 left
    (center ``(0, -radius)``).  Period ``2 pi radius / speed``; analytic.
    """
    r = positive("radius", radius, unit="m")
    direction = _direction(direction)
    path = CirclePath(r, center=(0.0, direction * r), start_angle=-direction * 0.5 * math.pi, direction=direction)
    return PathTrajectory(path, ConstantSpeed(speed))


def eight_2_66() -> LissajousTrajectory:
    """The "8" of eq. (2.66) (Sec. 2.6.3, Fig. 2.13); same as `LissajousTrajectory.eight_2_66`."""
    return LissajousTrajectory.eight_2_66()


def agile_eight_2_67() -> LissajousTrajectory:
    """The agile "8" of eq. (2.67) (Fig. 2.17); same as `LissajousTrajectory.agile_eight_2_67`."""
    return LissajousTrajectory.agile_eight_2_67()


#: Half of the general course (net turn pi to the right); `general_path` repeats it twice.
GENERAL_HALF_LAYOUT: tuple[Primitive, ...] = (
    Straight(300.0),
    Arc(150.0, math.radians(90.0)),
    Straight(200.0),
    Arc(80.0, math.radians(-60.0)),
    Straight(120.0),
    Arc(60.0, math.radians(150.0)),
    Straight(100.0),
)


def general_path(transition_length: float = 30.0) -> ClothoidSplinePath:
    """Geometry of `general_trajectory`: a closed C^5 course of straights and arcs.

    `GENERAL_HALF_LAYOUT` (300 m straight; 90 deg right turn of R = 150 m;
    200 m; 60 deg left of R = 80 m; 120 m; 150 deg right of R = 60 m; 100 m:
    net turn 180 deg right) repeated twice.  The second half is the first
    rotated by pi, so the course closes exactly whatever the transitions do.
    Starts at the origin heading +X, in the middle of the transition that
    closes the lap (which joins two straights, so it is a plain straight).
    """
    return ClothoidSplinePath(GENERAL_HALF_LAYOUT * 2, transition_length=transition_length, closed=True)


def general_trajectory(v_max: float = 20.0, a_lat_max: float = 3.0, smoothing_length: float = 60.0
                       ) -> PathTrajectory:
    """The "general motorcycle trajectory" of Sec. 2.5.3 (Figs. 2.7-2.9), re-designed.

    What the dissertation gives: figures only.  The course comes from its
    ref. [26]; the tracking error stays within 1 m; the motorcycle runs
    straight most of the time with some turns; the desired speed is
    "determined by the curvature of the trajectory"; it accelerates around
    120 s; the roll and steering angles are "small for such a small-curvature
    trajectory" (smaller than the ~15 deg of the 25 m "8").

    What we chose: the closed course `general_path` (2393 m per lap: radii
    150, 80 and 60 m, straights of 100-300 m, 30 m C^3 curvature transitions)
    at the `CurvatureSpeedProfile` speed with ``v_max = 20`` m/s,
    ``a_lat_max = 3`` m/s^2 and a 60 m envelope.  One lap takes 168.2 s; the
    speed stays within 11.14-20 m/s, the lateral acceleration below
    2.07 m/s^2 (steady roll 11.9 deg, less than the 25 m "8"'s 14.6 deg) and
    the longitudinal one within -2.76..+3.16 m/s^2, with acceleration peaks
    at 37, 83, 121 and 167 s (the text's event "around 120 s").
    ``bench/fig_paths.py`` prints these numbers.  Continuity C^5; periodic
    (``period`` is the lap time).
    """
    path = general_path()
    return PathTrajectory(path, CurvatureSpeedProfile(path, v_max, a_lat_max, smoothing_length))


def eight_25m_path(radius: float = 25.0, transition_length: float = 4.0) -> ClothoidSplinePath:
    """Geometry of `eight_25m_trajectory`: two loops of ``radius`` (m) through the origin.

    Layout ``[Arc(radius, +theta), Arc(radius, -theta)]``, closed, with a C^3
    curvature transition of ``transition_length`` m at both junctions (both at
    the crossing, where kappa goes +1/R -> -1/R).  ``theta`` (a little over
    2 pi) is solved so the curve closes: the curvature is odd about ``s = 0``
    and ``s = L/2`` and even about ``L/4``, so the "8" closes exactly when the
    origin lies on the normal at ``s = L/4``.  The price of the C^3 crossing
    is that the two passes through the origin cross at a small angle (+-
    ``heading(L/2) / 2``, 1.25 deg for the defaults) instead of touching, and
    each loop is tilted by about that angle; the arcs keep exactly
    ``radius``.  ``s = 0`` is the origin, heading +X, the first loop turning
    right (toward +Y, SAE).
    """
    r = positive("radius", radius, unit="m")
    lt = positive("transition_length", transition_length, unit="m")
    if not lt < 0.5 * math.pi * r:
        raise ConfigError(f"transition_length = {lt!r} m; accepted: < pi radius / 2 = {0.5 * math.pi * r:.6g} m")

    def build(theta, tol):
        return ClothoidSplinePath([Arc(r, theta), Arc(r, -theta)], transition_length=lt, closed=True,
                                  closure_tol=tol)

    def resid(theta):
        p = build(theta, math.inf)
        q = p.length / 4.0
        return float(p.position(q) @ p.tangent(q)) / r

    theta = optimize.brentq(resid, _TWO_PI - 0.5, _TWO_PI + 0.5, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return build(theta, 1e-6 * r)


def eight_25m_trajectory(radius: float = 25.0, v_min: float = 5.0, v_max: float = 8.0,
                         speed_cycles_per_lap: int = 4, transition_length: float = 4.0) -> PathTrajectory:
    """The "8" of Sec. 2.5.3 with circular radius 25 m (Figs. 2.10-2.11), re-designed.

    What the dissertation gives: an "8" of circular radius 25 m that starts
    at the origin; a desired speed "designed to be varying significantly"
    (Fig. 2.10(c), values not given); tracking errors larger than on the
    general course "mainly due to the quick change of the desired velocity
    profile"; a maximum roll angle of about 15 deg.

    What we chose: `eight_25m_path` (two R = 25 m loops, 4 m C^3 crossing
    transition, 314.2 m per lap) at
    ``v(s) = (v_min + v_max)/2 - (v_max - v_min)/2 cos(2 pi n s / L)`` with
    ``n = speed_cycles_per_lap`` (`HarmonicSpeed`): the speed swings between
    ``v_min = 5`` and ``v_max = 8`` m/s twice per loop, slowest at the
    crossing and at the far side of each loop.  8 m/s on 25 m is 2.56 m/s^2
    of lateral acceleration, a steady roll ``atan(v^2 / (g R))`` of 14.6 deg,
    as the text's ~15 deg; much faster speeds (14 m/s: 38.6 deg) would
    contradict it.  Continuity C^5; periodic.
    """
    path = eight_25m_path(radius, transition_length)
    lo = positive("v_min", v_min, unit="m/s")
    hi = positive("v_max", v_max, unit="m/s")
    if not hi >= lo:
        raise ConfigError(f"v_max = {v_max!r} m/s; accepted: >= v_min = {v_min!r} m/s")
    n = integer("speed_cycles_per_lap", speed_cycles_per_lap, minimum=1)
    if hi == lo:
        return PathTrajectory(path, ConstantSpeed(lo))
    return PathTrajectory(path, HarmonicSpeed(0.5 * (lo + hi), -0.5 * (hi - lo), path.length / n))
