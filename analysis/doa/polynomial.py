"""Sparse multivariate polynomials for the SOS method, and the polytopic `PolynomialModel`.

A polynomial in ``n`` variables is a `Poly`: a dict from exponent tuples (length n) to
coefficients, ``{(2, 0): 1.0, (0, 1): -3.0}`` is ``x1^2 - 3 x2``. Coefficients may be numbers
or cvxpy expressions (the unknown coefficients of ``V`` and of the multipliers), so every
operation here only adds and multiplies coefficients.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from singletrack.errors import ConfigError

__all__ = ["Poly", "PolynomialModel", "monomials", "padd", "pmul", "pdiff", "peval", "lie", "neg", "gram_poly"]

Poly = dict  # exponent tuple -> coefficient


def monomials(n: int, dmin: int, dmax: int) -> list[tuple[int, ...]]:
    """Exponent tuples of the monomials in ``n`` variables of total degree ``dmin .. dmax``, by degree."""
    return [e for d in range(dmin, dmax + 1) for e in itertools.product(range(d + 1), repeat=n) if sum(e) == d]


def padd(a: Poly, b: Poly, s=1.0) -> Poly:
    """``a + s b``."""
    out = dict(a)
    for k, v in b.items():
        out[k] = out[k] + s * v if k in out else s * v
    return out


def pmul(a: Poly, b: Poly) -> Poly:
    """``a b``."""
    out: Poly = {}
    for (ka, va), (kb, vb) in itertools.product(a.items(), b.items()):
        k = tuple(i + j for i, j in zip(ka, kb))
        out[k] = out[k] + va * vb if k in out else va * vb
    return out


def pdiff(a: Poly, i: int) -> Poly:
    """``d a / d x_i`` (variable index ``i`` from 0)."""
    out: Poly = {}
    for k, v in a.items():
        if k[i] > 0:
            kk = list(k)
            kk[i] -= 1
            out[tuple(kk)] = v * k[i]
    return out


def peval(a: Poly, X: np.ndarray) -> np.ndarray:
    """Values of a numeric ``a`` at the points ``X``, shape (N, n) (or (n,)) -> (N,)."""
    X = np.atleast_2d(X)
    return sum(float(v) * np.prod(X ** np.array(k), axis=1) for k, v in a.items())


def lie(V: Poly, f: tuple[Poly, ...]) -> Poly:
    """The Lie derivative ``grad V . f`` of ``V`` along the polynomial vector field ``f`` (length n)."""
    out: Poly = {}
    for i, fi in enumerate(f):
        out = padd(out, pmul(pdiff(V, i), fi))
    return out


def neg(p: Poly) -> Poly:
    """``-p``."""
    return {k: -v for k, v in p.items()}


def gram_poly(Q, z) -> Poly:
    """``z' Q z`` as a Poly: ``Q`` of shape (m, m) numeric or a cvxpy matrix, ``z`` m exponent tuples."""
    out: Poly = {}
    for i, j in itertools.product(range(len(z)), repeat=2):
        k = tuple(a + b for a, b in zip(z[i], z[j]))
        out[k] = out[k] + Q[i, j] if k in out else Q[i, j]
    return out


@dataclass(frozen=True)
class PolynomialModel:
    """A polytopic polynomial model of a (possibly non-polynomial) closed loop, for ``"sos"``.

    In the scaled coordinates ``xi = x / scale``: for every ``xi`` with ``g_j(xi) >= 0`` for all
    domain polynomials, the true ``dxi/dt`` lies in the convex hull of ``vertices[k](xi)``. A
    recast or a Taylor model with a bounded remainder gives such a model; ``remainder`` states the
    bound. An SOS certificate then proves ``{V <= rho}`` (inside the domain) is in the DOA.

    Attributes
    ----------
    vertices : tuple of tuple of Poly
        ``K >= 1`` polynomial vector fields, each of length n (exponent tuple -> coefficient).
    domain : tuple of Poly
        Polynomials ``g_j`` with the model valid on ``{g_j >= 0 for all j}``; empty: everywhere.
    scale : numpy.ndarray, shape (n,)
        State scaling, ``x = scale * xi`` (state units).
    remainder : str
        The statement of the approximation and its bound.
    """

    vertices: tuple
    domain: tuple = ()
    scale: np.ndarray = field(default_factory=lambda: np.ones(1))
    remainder: str = ""

    def __post_init__(self) -> None:
        if not self.vertices:
            raise ConfigError("PolynomialModel: vertices is empty; accepted: at least one vector field")
        n = len(self.vertices[0])
        if any(len(f) != n for f in self.vertices) or np.asarray(self.scale).shape != (n,):
            raise ConfigError(f"PolynomialModel: vertex lengths {[len(f) for f in self.vertices]} and scale shape "
                              f"{np.asarray(self.scale).shape}; accepted: all equal to n = {n}")
        if np.any(~(np.asarray(self.scale, dtype=float) > 0)):
            raise ConfigError(f"PolynomialModel: scale = {self.scale!r}; accepted: all > 0")
