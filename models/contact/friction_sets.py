"""Friction sets of a contact cell: the box, the pyramid (polygon) and the disc.

Each cell i carries a tangential force ``f_i`` (N, shape (2,)) that Coulomb's law
confines to ``mu fz_i`` times a unit set ``F``:

``"box"``
    ``|f_x|, |f_y| <= mu fz``: the square that circumscribes the disc (x and y
    decouple; the set of the scalar and the uncoupled LCP).
``"pyramid"``
    The regular polygon with ``n_facets`` vertices on the unit circle, inscribed
    in the disc (a polyhedral cone over the normal load).
``"disc"``
    ``|f| <= mu fz``: the exact isotropic law, a second-order cone.

The polygonal sets (box and pyramid) are given by their vertices
(:func:`friction_polygon`, the support function ``max_k v_k . w`` enters the
network problem) or by their facets (:func:`polygon_facets`, ``a_k . f <= 1``
enters the compliance QP).  :func:`gauge` is the set's norm, the smallest
``t`` with ``f in t F``: a cell slips when ``gauge(f_i) = mu fz_i``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.sparse as sp

from singletrack._validate import integer, one_of, positive
from singletrack.errors import ModelError

__all__ = [
    "Cone",
    "CONES",
    "POLYGONAL_CONES",
    "FULL_SLIP_RTOL",
    "friction_polygon",
    "polygon_facets",
    "gauge",
    "cellwise_rows",
    "friction_limits",
    "check_loads",
    "full_slip_forces",
]

Cone = Literal["box", "pyramid", "disc"]
CONES: tuple[str, ...] = ("box", "pyramid", "disc")
POLYGONAL_CONES: tuple[str, ...] = ("box", "pyramid")

FULL_SLIP_RTOL = 1e-14
"""Relative margin of the full-slip test ``load >= (1 - FULL_SLIP_RTOL) sum mu fz_i``.

A load prescribed as exactly ``mu F_z`` (the sum of the cell limits) must be full
slip, not a failed solve of an infeasible problem; summing N cell limits rounds by
a few ulps, so the test allows 1e-14 relative (about 50 ulps)."""


def friction_polygon(cone: str, n_facets: int = 8) -> np.ndarray:
    """Vertices of the unit friction polygon.

    Parameters
    ----------
    cone : {"box", "pyramid"}
        ``"box"``: the four corners ``(+-1, +-1)``; ``"pyramid"``: ``n_facets``
        points on the unit circle.
    n_facets : int
        Number of sides of the pyramid, >= 3 (ignored for the box).

    Returns
    -------
    ndarray, shape (m, 2)
        Vertices ``v_k`` (dimensionless), counter-clockwise.  The support function
        of the set is ``max_k v_k . w``.
    """
    one_of("cone", cone, POLYGONAL_CONES)
    if cone == "box":
        return np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    m = integer("n_facets", n_facets, minimum=3)
    a = 2.0 * np.pi * np.arange(m) / m
    return np.column_stack([np.cos(a), np.sin(a)])


def polygon_facets(verts: np.ndarray) -> np.ndarray:
    """Facet normals of the polygon with unit vertices ``verts``.

    Parameters
    ----------
    verts : ndarray, shape (m, 2)
        Vertices, counter-clockwise (as from :func:`friction_polygon`).

    Returns
    -------
    ndarray, shape (m, 2)
        Rows ``a_k`` with the polygon ``{f : a_k . f <= 1 for all k}``.
    """
    m = len(verts)
    A = []
    for k in range(m):
        p, q = verts[k], verts[(k + 1) % m]
        nvec = np.array([q[1] - p[1], p[0] - q[0]])
        nvec = nvec / (nvec @ p)  # a . p = 1 on the facet
        A.append(nvec)
    return np.array(A)


def gauge(f: np.ndarray, cone: str, n_facets: int = 8) -> np.ndarray | float:
    """Norm of the friction set: the smallest ``t >= 0`` with ``f in t F``.

    Parameters
    ----------
    f : ndarray, shape (2,) or (N, 2)
        Tangential force(s), N.
    cone : {"box", "pyramid", "disc"}
    n_facets : int
        Sides of the pyramid.

    Returns
    -------
    float or ndarray, shape (N,)
        ``|f|`` (disc), ``max(|f_x|, |f_y|)`` (box) or ``max_k a_k . f`` (pyramid), N.
    """
    f = np.asarray(f, dtype=float)
    if cone == "disc":
        return np.linalg.norm(f) if f.ndim == 1 else np.linalg.norm(f, axis=1)
    if cone == "box":
        return np.max(np.abs(f), axis=-1)
    A = polygon_facets(friction_polygon(cone, n_facets))
    return np.max(A @ f) if f.ndim == 1 else np.max(A @ f.T, axis=0)


def cellwise_rows(coeffs: np.ndarray, n: int) -> sp.csc_matrix:
    """The same linear form on every cell: rows ``c_k . f_i`` for each coefficient pair.

    Parameters
    ----------
    coeffs : ndarray, shape (m, 2)
        Coefficients ``c_k`` (facet normals or vertices).
    n : int
        Number of cells.

    Returns
    -------
    scipy.sparse.csc_matrix, shape (m n, 2 n)
        Row ``k n + i`` is ``c_k0 f_xi + c_k1 f_yi`` for the ordering ``[f_x1..f_xN, f_y1..f_yN]``.
    """
    rows = [sp.hstack([sp.diags(np.full(n, c[0])), sp.diags(np.full(n, c[1]))]) for c in coeffs]
    return sp.vstack(rows).tocsc()


def friction_limits(fz, mu: float, n: int) -> np.ndarray:
    """Cell friction limits ``mu fz_i`` after checking the normal loads and ``mu``.

    Parameters
    ----------
    fz : array_like, shape (n,)
        Normal cell forces, N, finite and >= 0.
    mu : float
        Friction coefficient, > 0.
    n : int
        Number of cells the compliance or stiffness describes.

    Returns
    -------
    ndarray, shape (n,)
        ``mu fz``, N.
    """
    fz = np.asarray(fz, dtype=float).reshape(-1)
    if fz.shape != (n,):
        raise ModelError(f"fz has shape {fz.shape}; expected ({n},) to match the matrix")
    check_loads("fz", fz, unit="N")
    return positive("mu", mu) * fz


def check_loads(name: str, values, *, unit: str) -> np.ndarray:
    """``values`` as a float array whose entries are all finite and >= 0.

    Raises
    ------
    ModelError
        Naming the first bad entry: ``"fz[3] = -2.5 N; accepted: finite >= 0 (3 of 40 entries bad)"``.
    """
    arr = np.asarray(values, dtype=float).reshape(-1)
    bad = ~np.isfinite(arr) | (arr < 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ModelError(f"{name}[{i}] = {float(arr[i])!r} {unit}; accepted: finite >= 0 "
                         f"({int(bad.sum())} of {arr.size} entries bad)")
    return arr


def full_slip_forces(g_lim: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Every cell at its limit along one direction: ``f_i = g_i d/|d|``.

    Parameters
    ----------
    g_lim : ndarray, shape (N,)
        Cell limits ``mu fz_i``, N.
    direction : array_like, shape (2,)
        Sliding direction (any length; zero gives +x).

    Returns
    -------
    ndarray, shape (N, 2)
        Forces, N.
    """
    d = np.asarray(direction, dtype=float)
    nrm = np.linalg.norm(d)
    d = d / nrm if nrm > 0 else np.array([1.0, 0.0])
    return g_lim[:, None] * d[None, :]
