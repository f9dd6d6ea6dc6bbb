"""Meshes of an OCP: interval fractions, their validation, and refinement where the local error says so.

A mesh of N intervals is given as the fractions ``d_k = h_k / T`` of the
horizon (k = 0..N-1): positive, summing to 1.  Nodes sit at
``t_k = T * sum_{j<k} d_j``.  The uniform mesh is ``d_k = 1/N``.

`refine_fractions` splits the intervals whose local error (the CVODES
re-integration of `OCPResult.verify`, per interval) exceeds a tolerance,
instead of doubling N everywhere.
"""

from __future__ import annotations

import numpy as np

from singletrack._validate import integer, positive
from singletrack.errors import ConfigError

__all__ = ["FRACTION_SUM_TOL", "mesh_fractions", "mesh_nodes", "refine_fractions", "refined_mesh", "set_mesh"]

#: |sum(fractions) - 1| accepted: 1e-9 admits fractions written with ~10 significant digits (or summed
#: in floating point over N <= 1e6 intervals, error ~N * 1.1e-16) and rejects any real mistake; the
#: fractions are then divided by their sum so the nodes end exactly at T.
FRACTION_SUM_TOL = 1e-9


def mesh_fractions(mesh, N: int) -> np.ndarray:
    """Validated interval fractions, shape (N,); ``mesh=None`` is uniform.

    Raises
    ------
    ConfigError
        If ``mesh`` is not N finite positive numbers summing to 1 within `FRACTION_SUM_TOL`.
    """
    N = integer("OCP: N", N, minimum=1)
    if mesh is None:
        return np.full(N, 1.0 / N)
    try:
        d = np.asarray(mesh, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"OCP: mesh = {mesh!r}; accepted: N = {N} interval fractions") from None
    if d.size != N:
        raise ConfigError(f"OCP: mesh has {d.size} fractions; accepted: N = {N} (one per interval)")
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        bad = int(np.flatnonzero(~(np.isfinite(d) & (d > 0)))[0])
        raise ConfigError(f"OCP: mesh[{bad}] = {float(d[bad])!r}; accepted: finite > 0")
    s = float(np.sum(d))
    if abs(s - 1.0) > FRACTION_SUM_TOL:
        raise ConfigError(f"OCP: mesh fractions sum to {s!r}; accepted: 1 within {FRACTION_SUM_TOL:g}")
    return d / s


def mesh_nodes(fractions: np.ndarray) -> np.ndarray:
    """Node positions as fractions of the horizon, shape (N+1,), from 0 to exactly 1."""
    t = np.concatenate([[0.0], np.cumsum(fractions)])
    t[-1] = 1.0
    return t


def refine_fractions(fractions: np.ndarray, interval_error: np.ndarray, tol: float, *, order: int = 5,
                     max_split: int = 8) -> np.ndarray:
    """Split the intervals whose local error exceeds ``tol``.

    An interval of a scheme of order ``order`` (Radau IIA of degree d has
    local error O(h^(2d)) at its end, ``order = 2d - 1`` globally, so the
    local error falls like ``h^(order+1)``) split into m equal parts has a
    local error of about ``e / m^(order+1)`` each; m is the smallest integer
    bringing that below ``tol`` (at most ``max_split``).  Intervals within
    ``tol`` are kept.

    Parameters
    ----------
    fractions : numpy.ndarray, shape (N,)
    interval_error : numpy.ndarray, shape (N,)
        Local error of each interval (e.g. `Verification.interval_deviation`); inf splits by ``max_split``.
    tol : float
        Local error accepted, in the units of ``interval_error``.
    order : int
        Global order of the scheme.
    max_split : int

    Returns
    -------
    numpy.ndarray, shape (N',)
        The new fractions (N' >= N; equal to ``fractions`` when no interval exceeds ``tol``).
    """
    d = np.asarray(fractions, dtype=float).reshape(-1)
    e = np.asarray(interval_error, dtype=float).reshape(-1)
    if e.shape != d.shape:
        raise ConfigError(f"refine_fractions: interval_error has shape {e.shape}; accepted: {d.shape}")
    tol = positive("refine_fractions: tol", tol)
    order = integer("refine_fractions: order", order, minimum=1)
    max_split = integer("refine_fractions: max_split", max_split, minimum=2)
    out = []
    for dk, ek in zip(d, e):
        if ek <= tol:
            out.append(dk)
            continue
        m = max_split if not np.isfinite(ek) else int(np.clip(np.ceil((ek / tol) ** (1.0 / (order + 1))), 2, max_split))
        out.extend([dk / m] * m)
    return np.array(out)


def refined_mesh(result, tol: float, *, order: int = 5, max_split: int = 8) -> np.ndarray:
    """`refine_fractions` of a verified `OCPResult`: its mesh (from ``result.t``) and its interval errors.

    Pass the returned fractions as ``OCP(..., N=len(m), mesh=m)`` and warm-start from ``result``.
    """
    v = getattr(result, "verification", None)
    if v is None or v.interval_deviation is None:
        raise ConfigError("refined_mesh: the result has no verification; solve with verify=True")
    t = np.asarray(result.t, dtype=float)
    return refine_fractions(np.diff(t) / (t[-1] - t[0]), v.interval_deviation, tol, order=order,
                            max_split=max_split)


def set_mesh(ocp, fractions) -> None:
    """Give ``ocp`` (an `OCP` of ``N`` intervals) the mesh ``fractions`` (validated by `mesh_fractions`).

    For OCPs built by a factory with a uniform mesh (e.g.
    `singletrack.ocp.maneuvers.build_maneuver` at ``N = len(fractions)``);
    any solver already built for ``ocp`` is dropped.
    """
    ocp.fractions = mesh_fractions(fractions, ocp.N)
    ocp._changed()
