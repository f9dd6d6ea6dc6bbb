"""Paths from a CSV of waypoints: a C^4 quintic spline through x, y points, open or closed.

File format (`read_waypoints`)
------------------------------
One waypoint per row, ``x, y`` in m (SAE: Y to the right), comma-separated; extra columns
are refused.  Blank rows and rows starting with ``#`` are skipped; a first row whose two
fields are not numbers is a header (``x,y``).  The path is **closed** when the last row
repeats the first (that row is then dropped), **open** otherwise.

Checks (each a `ConfigError` naming the file and the row, 1-based as an editor shows it):
a missing, unreadable, non-UTF-8 or empty file; a field that is not a finite number; fewer
than `MIN_POINTS` distinct points; two consecutive points closer than `DUPLICATE_TOL`
times the path's extent (a duplicate); a turn of more than `CUSP_DEG` between the segments
into and out of a point (a cusp: the path reverses, and no regular curve passes through
both segments' directions there).  A path may cross itself (an "8").

Fit (`path_from_csv`)
---------------------
The points are interpolated by a quintic B-spline in the chord-length parameter
(``scipy.interpolate.make_interp_spline``, ``k = 5``): simple interior knots make it C^4,
the class the EIC's dynamic inversion needs (`require_continuity`).  Closed paths use
periodic end conditions (C^4 across the start), open ones scipy's not-a-knot ends.  The
spline is wrapped as a `ParametricPath` (arc length by quadrature, exact derivatives to
4th order from the spline's own).  A spline that overshoots into a loop or a stationary
point between waypoints is refused by `ParametricPath` and reported with the file's name.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path as FilePath

import numpy as np

from singletrack.errors import ConfigError
from singletrack.ocp.paths.curves import ParametricPath

__all__ = ["MIN_POINTS", "DUPLICATE_TOL", "CUSP_DEG", "read_waypoints", "fit_waypoints", "path_from_csv"]

#: Fewest distinct waypoints: a quintic spline needs k + 1 = 6.
MIN_POINTS = 6
#: Consecutive points closer than this fraction of the bounding box's diagonal are duplicates.
DUPLICATE_TOL = 1e-9
#: A turn of more than this between consecutive segments is a cusp, deg.
CUSP_DEG = 135.0


def _number(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def read_waypoints(file: str | os.PathLike) -> tuple[np.ndarray, bool, list[int]]:
    """The waypoints of ``file`` (module docstring), validated.

    Returns
    -------
    xy : numpy.ndarray, shape (n, 2)
        Distinct waypoints, m (a closing repeat of the first removed).
    closed : bool
        The last row repeated the first.
    rows : list of int
        The file row of each waypoint (for messages).
    """
    path = FilePath(file)
    where = f"path file {str(path)!r}"
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{where} does not exist; accepted: a CSV file of x, y waypoints") from None
    except IsADirectoryError:
        raise ConfigError(f"{where} is a directory; accepted: a CSV file of x, y waypoints") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{where} is not UTF-8 text (byte {exc.start}); accepted: a CSV file of x, y "
                          "waypoints") from None
    except OSError as exc:
        raise ConfigError(f"{where} cannot be read ({exc.strerror}); accepted: a readable CSV file") from None
    points, rows, first = [], [], True
    for number, fields in enumerate(csv.reader(text.splitlines()), start=1):
        fields = [f.strip() for f in fields]
        if not fields or all(not f for f in fields) or fields[0].startswith("#"):
            continue
        if len(fields) != 2:
            raise ConfigError(f"{where}, row {number}: {len(fields)} fields {fields!r}; accepted: two, x, y in m")
        x, y = _number(fields[0]), _number(fields[1])
        header, first = first and x is None and y is None, False
        if header:
            continue
        if x is None or y is None:
            bad = fields[0] if x is None else fields[1]
            raise ConfigError(f"{where}, row {number}: {bad!r} is not a finite number; accepted: x, y in m")
        points.append((x, y))
        rows.append(number)
    if not points:
        raise ConfigError(f"{where} has no waypoints; accepted: at least {MIN_POINTS} rows x, y")
    xy = np.array(points, dtype=float)
    extent = float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0))))
    tol = DUPLICATE_TOL * max(extent, 1e-300)
    closed = len(xy) > 1 and float(np.hypot(*(xy[-1] - xy[0]))) <= tol
    if closed:
        xy, rows = xy[:-1], rows[:-1]
    if len(xy) < MIN_POINTS:
        raise ConfigError(f"{where} has {len(xy)} distinct waypoints; accepted: at least {MIN_POINTS} (a quintic "
                          "spline)")
    seg = np.diff(np.vstack([xy, xy[:1]]) if closed else xy, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    for i in np.nonzero(length <= tol)[0]:
        j = (i + 1) % len(xy)
        raise ConfigError(f"{where}, row {rows[j]}: waypoint ({xy[j, 0]:g}, {xy[j, 1]:g}) repeats row {rows[i]}; "
                          "accepted: distinct consecutive waypoints")
    d = seg / length[:, None]
    turns = range(len(d)) if closed else range(1, len(d))
    for k in turns:
        a, b = d[k - 1], d[k]
        angle = math.degrees(math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b)))
        if abs(angle) > CUSP_DEG:
            raise ConfigError(f"{where}, row {rows[k]}: the path turns {abs(angle):.1f} deg at waypoint "
                              f"({xy[k, 0]:g}, {xy[k, 1]:g}) (a cusp); accepted: turns of at most {CUSP_DEG:g} "
                              "deg between consecutive segments")
    return xy, closed, rows


def fit_waypoints(file: str | os.PathLike):
    """The quintic B-spline through the waypoints of ``file`` in their chord-length parameter.

    Returns
    -------
    spline : scipy.interpolate.BSpline
        ``u -> (x, y)`` in m, ``k = 5``; periodic (C^4 across the start) when closed.
    closed : bool
        The file's last row repeats its first.
    period : float
        Chord length of the waypoint polygon (closed: including the closing segment), m: the
        parameter range ``[0, period]``.
    """
    from scipy.interpolate import make_interp_spline

    xy, closed, _ = read_waypoints(file)
    pts = np.vstack([xy, xy[:1]]) if closed else xy
    u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    spline = make_interp_spline(u, pts, k=5, bc_type="periodic" if closed else None)
    return spline, closed, float(u[-1])


def path_from_csv(file: str | os.PathLike, n_panels: int = 1024) -> ParametricPath:
    """The C^4 quintic-spline path through the waypoints of ``file`` (module docstring).

    Parameters
    ----------
    file : path
        CSV of x, y waypoints, m.
    n_panels : int
        Panels of the arc-length table of the `ParametricPath`.

    Returns
    -------
    ParametricPath
        ``continuity = 4``; ``closed`` when the file's last row repeats its first; its
        parameter ``tau`` is the spline's chord-length parameter (`fit_waypoints`).
    """
    spline, closed, period = fit_waypoints(file)
    derivs = [spline] + [spline.derivative(k) for k in range(1, 5)]

    def fn(tau, order):
        t = np.asarray(tau, dtype=float)
        if closed:
            t = np.mod(t, period)
        return np.stack([derivs[k](t) for k in range(order + 1)])

    try:
        return ParametricPath(fn, (0.0, period), closed=closed, continuity=4, n_panels=n_panels)
    except ConfigError as exc:
        raise ConfigError(f"path file {str(file)!r}: the quintic spline through its waypoints is not a regular "
                          f"curve ({exc}); accepted: waypoints dense enough that the spline has no loop or "
                          "stationary point between them") from None
