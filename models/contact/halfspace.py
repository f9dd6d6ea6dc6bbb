"""Boussinesq-Cerruti half-space compliance of uniformly loaded rectangular cells.

The tangential surface displacement of an elastic half-space (shear modulus G,
Poisson's ratio nu) under a tangential point force is Cerruti's solution
(Johnson, Contact Mechanics, 1985, eq. 3.86a).  Integrated in closed form over
a rectangle it gives the influence coefficient of a cell
(:func:`cerruti_rectangle`), and with it the compliance ``C`` (m/N) that maps
cell forces to surface displacements ``u = C f``:

- :func:`halfspace_compliance`: the dense N x N matrix for any cell layout;
- :func:`grid_compliance`: on a regular grid of equal rectangles the coefficient
  of cell j on cell i depends only on the offset ``(x_i - x_j, y_i - y_j)``: the
  compliance is block-Toeplitz.  :class:`GridCompliance` stores the kernel on the
  ``(2 n_x - 1) x (2 n_y - 1)`` offsets and applies ``u = C f`` by a zero-padded
  FFT convolution in O(n log n) time and O(n) memory, never forming the matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from singletrack._validate import in_range, one_of, positive
from singletrack.errors import ModelError

__all__ = ["cerruti_rectangle", "halfspace_compliance", "GridCompliance", "grid_compliance"]


def _moduli(G: float, nu: float) -> tuple[float, float]:
    """Shear modulus G > 0 (Pa) and Poisson's ratio nu in [0, 0.5] of the half-space."""
    return positive("G", G, unit="Pa"), in_range("nu", nu, 0.0, 0.5)


def _xlog(x, y):
    """x ln(y + sqrt(x^2 + y^2)), with the limit 0 at x = 0, stable for y << 0 (asinh form)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ax = np.abs(x)
        safe = np.where(ax > 0, ax, 1.0)
        return np.where(ax > 0, x * (np.arcsinh(y / safe) + np.log(safe)), 0.0)


def cerruti_rectangle(dx, dy, a, b, G: float, nu: float):
    """x-displacement at offset (dx, dy) from the centre of a ``2a x 2b`` rectangle
    carrying a unit x-force spread uniformly over it, m/N.

    Cerruti's point-force solution at z = 0 (Johnson, Contact Mechanics, 1985,
    eq. 3.86a), ``u_x = Q/(4 pi G) [2(1 - nu)/r + 2 nu x^2/r^3]``, integrated in
    closed form over the rectangle (Love 1929 type primitives
    ``d2/dxdy [x ln(y+r) + y ln(x+r)] = 1/r`` and ``d2/dxdy [y ln(x+r)] = x^2/r^3``).

    Parameters
    ----------
    dx, dy : array_like
        Offsets of the field point from the rectangle centre, m (broadcast).
    a, b : array_like
        Half sides along x and y, m (broadcast).
    G : float
        Shear modulus, Pa.
    nu : float
        Poisson's ratio.
    """
    def I1(x, y):
        return _xlog(x, y) + _xlog(y, x)

    def I2(x, y):
        return _xlog(y, x)

    def rect(F):
        return F(dx + a, dy + b) - F(dx - a, dy + b) - F(dx + a, dy - b) + F(dx - a, dy - b)

    area = 4.0 * a * b
    return (2.0 * (1.0 - nu) * rect(I1) / area + 2.0 * nu * rect(I2) / area) / (4.0 * np.pi * G)


@dataclass(frozen=True)
class GridCompliance:
    """Compliance ``C`` (N x N, m/N) of cells on a regular grid, applied by FFT.

    Behaves like the dense matrix of :func:`halfspace_compliance`
    for ``C @ f`` (f of shape (N,) or (N, k)); ``toarray()`` forms it explicitly.

    Attributes
    ----------
    index : ndarray of int, shape (N, 2)
        Grid indices (i_x, i_y) of the cells, 0-based.
    grid_shape : tuple of int
        (n_x, n_y) of the bounding grid.
    kernel : ndarray, shape (2 n_x - 1, 2 n_y - 1)
        Influence coefficient at offset (d_x, d_y), stored at [d_x + n_x - 1, d_y + n_y - 1], m/N.
    kernel_hat : ndarray, complex
        rfft2 of the wrapped kernel on the (2 n_x, 2 n_y) padded grid.
    """

    index: np.ndarray
    grid_shape: tuple
    kernel: np.ndarray
    kernel_hat: np.ndarray

    @property
    def n(self) -> int:
        return len(self.index)

    @property
    def shape(self) -> tuple:
        return (self.n, self.n)

    def diagonal(self) -> np.ndarray:
        nx, ny = self.grid_shape
        return np.full(self.n, self.kernel[nx - 1, ny - 1])

    def matvec(self, f) -> np.ndarray:
        """u = C f for f of shape (N,), m."""
        nx, ny = self.grid_shape
        grid = np.zeros((nx, ny))
        grid[self.index[:, 0], self.index[:, 1]] = f
        px, py = 2 * nx, 2 * ny
        u = np.fft.irfft2(np.fft.rfft2(grid, s=(px, py)) * self.kernel_hat, s=(px, py))
        return u[self.index[:, 0], self.index[:, 1]]

    def __matmul__(self, f):
        f = np.asarray(f, dtype=float)
        if f.shape[0] != self.n:
            raise ModelError(f"operand has {f.shape[0]} rows; the compliance has {self.n} cells")
        if f.ndim == 1:
            return self.matvec(f)
        return np.column_stack([self.matvec(f[:, k]) for k in range(f.shape[1])])

    def toarray(self) -> np.ndarray:
        """The dense N x N matrix, m/N (for checks and dense methods)."""
        nx, ny = self.grid_shape
        d = self.index[:, None, :] - self.index[None, :, :]
        return self.kernel[d[..., 0] + nx - 1, d[..., 1] + ny - 1]


def grid_compliance(centers, spacing, G: float, nu: float, direction: str = "x",
                    rtol: float = 1e-9) -> GridCompliance:
    """FFT half-space compliance for cells on a regular grid.

    Parameters
    ----------
    centers : array, shape (N, 2)
        Cell centres, m; must lie on a grid ``origin + (i h_x, j h_y)``.
    spacing : float or (2,)
        Grid steps (h_x, h_y), m; the cells are the full ``h_x x h_y`` rectangles.
    G, nu : float
        Shear modulus (Pa) and Poisson's ratio.
    direction : {"x", "y"}
        Which in-plane displacement/force pair (the y kernel swaps the roles of x and y).
    rtol : float
        Tolerance (relative to the step) of the on-grid check.

    Raises
    ------
    ModelError
        If the centres are not on the grid.
    """
    c = np.asarray(centers, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or len(c) == 0:
        raise ModelError(f"centers has shape {c.shape}; expected (N, 2), N >= 1")
    h = np.broadcast_to(np.asarray(spacing, dtype=float), (2,)).copy()
    if np.any(h <= 0):
        raise ModelError(f"spacing={spacing!r}: grid steps must be > 0 (m)")
    G, nu = _moduli(G, nu)
    one_of("direction", direction, ("x", "y"))
    q = (c - c.min(axis=0)) / h
    idx = np.rint(q).astype(int)
    if np.abs(q - idx).max() > rtol * max(1.0, q.max()):
        raise ModelError("centers are not on a regular grid with the given spacing")
    if len(np.unique(idx, axis=0)) != len(idx):
        raise ModelError("two cells share a grid position")
    nx, ny = idx.max(axis=0) + 1
    DX, DY = np.meshgrid(np.arange(-(nx - 1), nx) * h[0], np.arange(-(ny - 1), ny) * h[1], indexing="ij")
    if direction == "x":
        ker = cerruti_rectangle(DX, DY, h[0] / 2, h[1] / 2, G, nu)
    else:
        ker = cerruti_rectangle(DY, DX, h[1] / 2, h[0] / 2, G, nu)
    px, py = 2 * nx, 2 * ny
    wrapped = np.zeros((px, py))
    ix = np.arange(-(nx - 1), nx) % px
    iy = np.arange(-(ny - 1), ny) % py
    wrapped[np.ix_(ix, iy)] = ker
    return GridCompliance(index=idx, grid_shape=(int(nx), int(ny)), kernel=ker,
                          kernel_hat=np.fft.rfft2(wrapped))


def halfspace_compliance(centers, half_widths, G: float, nu: float) -> np.ndarray:
    """Tangential influence coefficients of uniformly loaded rectangles on a half-space.

    ``C[i, j]`` is the x-displacement at the centre of cell i (m) per unit x-force
    (N) spread uniformly over rectangle j: Cerruti's point-force solution (Johnson,
    Contact Mechanics, eq. 3.86a at z = 0)::

        u_x = (1 + nu)/(2 pi E) Q [ 2(1 - nu)/r + 2 nu x^2 / r^3 ]
            = Q/(4 pi G) [ 2(1 - nu)/r + 2 nu x^2/r^3 ]

    integrated in closed form over the rectangle (Love 1929 type expressions).

    Parameters
    ----------
    centers : array, shape (N, 2)
        Cell centres, m.
    half_widths : array, shape (2,) or (N, 2)
        Half side lengths (a, b) of each rectangle, m.
    G : float
        Shear modulus, Pa.
    nu : float
        Poisson's ratio, in [0, 0.5].

    Returns
    -------
    ndarray, shape (N, N)
        Compliance for the x problem (the y problem is the same with x and y swapped;
        for square cells on a symmetric grid it is the transpose-symmetric analogue).
    """
    c = np.asarray(centers, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2:
        raise ModelError(f"centers has shape {c.shape}; expected (N, 2)")
    hw = np.broadcast_to(np.asarray(half_widths, dtype=float), c.shape)
    if np.any(hw <= 0):
        raise ModelError("half_widths must be > 0")
    G, nu = _moduli(G, nu)
    dx = c[:, None, 0] - c[None, :, 0]
    dy = c[:, None, 1] - c[None, :, 1]
    return cerruti_rectangle(dx, dy, hw[None, :, 0], hw[None, :, 1], G, nu)
