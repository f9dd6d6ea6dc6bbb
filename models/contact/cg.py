"""Fast tangential contact: FFT compliance on regular grids and a projected
conjugate-gradient solver of the box-friction problem.

**Compliance.** On a regular grid of equal rectangles (side ``2a x 2b``) the
Boussinesq-Cerruti influence coefficient of cell j on cell i depends only on the
offset ``(x_i - x_j, y_i - y_j)``: the compliance is block-Toeplitz.
:class:`GridCompliance` stores the kernel on the ``(2 n_x - 1) x (2 n_y - 1)``
offsets and applies ``u = C f`` by a zero-padded FFT convolution in
O(n log n) time and O(n) memory, never forming the N x N matrix.

**Solver.** :func:`pk_cg_box` solves the convex QP (Kalker's minimum complementary
energy, box friction set)::

    min_f 1/2 f^T C f - s^T (sum_g f)     s.t. |f_i| <= g_i                (shift s given)
    min_f 1/2 f^T C f                       s.t. |f_i| <= g_i, sum_g f = Q   (totals Q given)

by the conjugate gradient method of Polonsky and Keer (Wear 231, 1999),
adapted to two-sided bounds: CG on the free set (cells strictly inside their
bounds, plus bound cells whose gradient points inward), with the residual
projected onto ``sum f = const`` of each group; each step is followed by the
exact Euclidean projection onto ``{|f_i| <= g_i, sum_g f = Q_g}`` (a monotone
piecewise-linear 1-D root found by sorting breakpoints), so slip cells sit
*exactly* on their bound and the stick/slip classification is exact; the CG
recursion restarts whenever the free set changes.  Convergence is declared on
the KKT conditions themselves: stick cells ``|u_i - s| <= tol |s|_max``, slip
cells with ``(s - u_i) f_i >= 0`` (slip along the friction force).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from singletrack.errors import ConfigError, ModelError

__all__ = ["cerruti_rectangle", "GridCompliance", "grid_compliance", "pk_cg_box", "PKResult"]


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

    Behaves like the dense matrix of :func:`~singletrack.models.contact.stick_slip.halfspace_compliance`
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
    if not (G > 0):
        raise ConfigError(f"G={G!r}: shear modulus must be > 0")
    if not (0.0 <= nu <= 0.5):
        raise ConfigError(f"nu={nu!r}: Poisson's ratio must be in [0, 0.5]")
    if direction not in ("x", "y"):
        raise ConfigError(f"direction={direction!r}: accepted 'x', 'y'")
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


@dataclass(frozen=True)
class PKResult:
    """Result of :func:`pk_cg_box`.

    Attributes
    ----------
    f : ndarray, shape (M,)
        Forces, N.
    shift : ndarray, shape (n_groups,)
        Rigid shift of each group, m (the multiplier of ``sum_g f = Q_g``, or the given one).
    u : ndarray, shape (M,)
        Displacements C f, m.
    stick : ndarray of bool, shape (M,)
        Strictly inside the bound (slip cells sit exactly on it).
    iterations : int
    converged : bool
    kkt_residual : float
        max over cells of the KKT violation divided by max |s|, |u| (dimensionless).
    """

    f: np.ndarray
    shift: np.ndarray
    u: np.ndarray
    stick: np.ndarray
    iterations: int
    converged: bool
    kkt_residual: float


def _project_sum(z, lo, hi, target):
    """argmin ||f - z|| s.t. lo <= f <= hi, sum f = target (exact; sum(lo) <= target <= sum(hi)).

    f = clip(z + lam, lo, hi) with phi(lam) = sum f nondecreasing and piecewise linear
    in lam; its breakpoints are lo - z and hi - z.
    """
    if len(z) == 0:
        return z
    bp = np.concatenate([lo - z, hi - z])
    slope_change = np.concatenate([np.ones(len(z)), -np.ones(len(z))])  # a cell frees, then saturates
    order = np.argsort(bp, kind="mergesort")
    bp, dslope = bp[order], slope_change[order]
    # phi at the breakpoints: start at lam -> -inf (sum lo), slope = #free cells
    slope = np.concatenate([[0.0], np.cumsum(dslope)[:-1]])
    phi = lo.sum() + np.concatenate([[0.0], np.cumsum(np.diff(bp) * slope[1:])])
    k = int(np.searchsorted(phi, target, side="left"))
    if k == 0:
        lam = bp[0]
    elif k >= len(bp):
        lam = bp[-1]
    else:
        s = slope[k]
        lam = bp[k - 1] + (target - phi[k - 1]) / s if s > 0 else bp[k]
    f = np.clip(z + lam, lo, hi)
    # remove rounding: put the residual on the free cells
    free = (f > lo) & (f < hi)
    if free.any():
        f[free] += (target - f.sum()) / free.sum()
        f = np.clip(f, lo, hi)
    return f


def pk_cg_box(matvec, g, groups=None, Q=None, shift=None, tol: float = 1e-10, max_iter: int = 2000,
              f0=None) -> PKResult:
    """Projected CG (Polonsky-Keer type) for the box-friction tangential QP.

    Parameters
    ----------
    matvec : callable
        ``u = matvec(f)``: the compliance (SPD), f and u of shape (M,), m/N.
    g : array, shape (M,)
        Bounds ``|f_i| <= g_i`` (mu f_z), N, >= 0.
    groups : array of int, shape (M,), optional
        Group of each unknown (0 .. n_groups-1), e.g. 0 for x and 1 for y forces;
        each group has its own total/shift. Default: one group.
    Q : array, shape (n_groups,), optional
        Prescribed totals, N (with ``|Q_g| < sum_g g``). Exactly one of Q and shift.
    shift : array, shape (n_groups,), optional
        Prescribed rigid shifts, m.
    tol : float
        KKT tolerance relative to the displacement scale.
    max_iter : int
        Iteration guard.
    f0 : array, shape (M,), optional
        Warm start (projected onto the feasible set).

    Returns
    -------
    PKResult
    """
    g = np.asarray(g, dtype=float).reshape(-1)
    m = len(g)
    grp = np.zeros(m, int) if groups is None else np.asarray(groups, int).reshape(-1)
    if grp.shape != (m,):
        raise ModelError(f"groups has shape {grp.shape}; expected ({m},)")
    ng = int(grp.max()) + 1 if m else 1
    if (Q is None) == (shift is None):
        raise ConfigError("give exactly one of Q (totals, N) and shift (m)")
    total = Q is not None
    val = np.asarray(Q if total else shift, dtype=float).reshape(-1)
    if val.shape != (ng,):
        raise ModelError(f"Q/shift has shape {val.shape}; expected ({ng},)")
    members = [np.nonzero(grp == k)[0] for k in range(ng)]
    if total:
        for k, ix in enumerate(members):
            if abs(val[k]) >= g[ix].sum():
                raise ModelError(f"group {k}: |Q| = {abs(val[k])!r} >= sum g = {g[ix].sum()!r} (full slip)")
    lo, hi = -g, g

    def project(z, mask):
        """Project z on the feasible set, moving only the cells in ``mask``."""
        if np.all(z >= lo) and np.all(z <= hi):
            return z  # inside the box; the zero-sum CG step kept every total
        out = z.copy()
        for k, ix in enumerate(members):
            sel = ix[mask[ix]]
            if total:
                fixed = ix[~mask[ix]]
                out[sel] = _project_sum(z[sel], lo[sel], hi[sel], val[k] - out[fixed].sum())
            else:
                out[sel] = np.clip(z[sel], lo[sel], hi[sel])
        return out

    if f0 is None:
        f = np.zeros(m)
        if total:
            for k, ix in enumerate(members):
                f[ix] = val[k] * g[ix] / g[ix].sum()  # feasible: |f_i| < g_i
    else:
        f = project(np.asarray(f0, float).reshape(-1), np.ones(m, bool))
    u = matvec(f)
    fresh = True
    gmax = max(g.max(), 1e-300)
    t = np.zeros(m)
    G_old = 1.0
    F_old = None
    s = val.copy() if not total else np.zeros(ng)
    kkt = np.inf
    it = 0
    for it in range(1, max_iter + 1):
        inner = (f > lo) & (f < hi)
        if total:
            for k, ix in enumerate(members):
                sel = ix[inner[ix]]
                s[k] = u[sel].mean() if len(sel) else s[k]
        r = u - s[grp]  # gradient of the Lagrangian
        up, dn = f >= hi, f <= lo
        enter = (up & (r > 0)) | (dn & (r < 0))
        scale = max(np.abs(s).max(), np.abs(u).max(), 1e-300)
        kkt = max(np.abs(r[inner]).max() if inner.any() else 0.0,
                  np.abs(r[enter]).max() if enter.any() else 0.0) / scale
        if kkt <= tol:
            if fresh:
                return PKResult(f, s.copy(), u, inner, it, True, float(kkt))
            u = matvec(f)  # remove the drift of the recursive update, then re-test
            fresh = True
            continue
        F = inner | enter
        rF = np.where(F, r, 0.0)
        if total:
            for ix in members:
                sel = ix[F[ix]]
                if len(sel):
                    rF[sel] -= rF[sel].mean()
        G_new = float(rF @ rF)
        same = F_old is not None and np.array_equal(F, F_old)
        beta = G_new / G_old if (same and G_old > 0) else 0.0
        t = rF + beta * t
        t[~F] = 0.0
        q = matvec(t)
        tq = float(t @ q)
        if not (tq > 0):
            break
        tau = float(rF @ t) / tq
        z = f - tau * t
        f_new = project(z, F)
        # one matvec per step when the projection did not move anything (it only
        # spreads a rounding residual then); u is recomputed exactly before the
        # KKT test can accept
        if np.abs(f_new - z).max() <= 1e-13 * gmax:
            u = u - tau * q
            fresh = False
        else:
            u = matvec(f_new)
            fresh = True
        f = f_new
        G_old = G_new
        F_old = F
    return PKResult(f, s.copy(), u, (f > lo) & (f < hi), it, False, float(kkt))
