"""The constraint sets of a TOPP problem stacked for the solvers: `CompiledStages`.

Every method (`singletrack.ocp.topp.reachability`, `~singletrack.ocp.topp.socp`,
`~singletrack.ocp.topp.toppra_adapter`) works on the primitive rows of all
constraint objects at once (`singletrack.ocp.topp.constraints.StageData`, one
per constraint), stacked here with rows first and grid points last.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CompiledStages"]


@dataclass(frozen=True)
class CompiledStages:
    """All primitive rows of a problem stacked (rows x grid).

    Attributes
    ----------
    lin_up, lin_lo : numpy.ndarray, shape (J, 2, N+1)
        Linear rows ``(u0, u1)`` (``a <= u0 + u1 b``) and ``(l0, l1)`` (``a >= l0 + l1 b``).
    ell_up, ell_lo : numpy.ndarray, shape (J, 4, N+1)
        Half ellipses ``(a0, c, A, r)``.
    power : numpy.ndarray, shape (J, 2, N+1)
        Power rows ``(p, c)``: ``a <= p / sqrt(b) - c b``.
    cap : numpy.ndarray, shape (N+1,)
        ``b <= cap``, m^2/s^2: the smallest of the caps and the ellipses' tips ``1/r``.
    """

    lin_up: np.ndarray
    lin_lo: np.ndarray
    ell_up: np.ndarray
    ell_lo: np.ndarray
    power: np.ndarray
    cap: np.ndarray

    @classmethod
    def of(cls, stages) -> CompiledStages:
        """Stack the `StageData` of each constraint (a sequence, at least one)."""
        cat = lambda key: np.concatenate([getattr(st, key) for st in stages], axis=0)  # noqa: E731
        cap = np.min(np.stack([st.b_cap for st in stages] + [np.full_like(stages[0].b_cap, np.inf)]), axis=0)
        for st in stages:
            for _, _, _, r in st.ell_upper:
                cap = np.minimum(cap, np.where(r > 0, 1.0 / np.where(r > 0, r, 1.0), np.inf))
            for _, _, _, r in st.ell_lower:
                cap = np.minimum(cap, np.where(r > 0, 1.0 / np.where(r > 0, r, 1.0), np.inf))
        return cls(cat("lin_upper"), cat("lin_lower"), cat("ell_upper"), cat("ell_lower"), cat("power"), cap)

    def amax(self, b: np.ndarray, sl=slice(None)) -> np.ndarray:
        """Largest admissible ``a`` at ``b`` (m^2/s^2) on the grid points ``sl``, m/s^2."""
        out = np.full(b.shape, np.inf)
        for u0, u1 in self.lin_up[:, :, sl]:
            out = np.minimum(out, u0 + u1 * b)
        for a0, c, A, r in self.ell_up[:, :, sl]:
            rb = r * b
            out = np.minimum(out, a0 - c * b + A * np.sqrt(np.clip(1.0 - rb * rb, 0.0, None)))
        for p, c in self.power[:, :, sl]:
            with np.errstate(divide="ignore"):
                out = np.minimum(out, np.where(b > 0, p / np.sqrt(np.maximum(b, 1e-300)), np.inf) - c * b)
        return out

    def amin(self, b: np.ndarray, sl=slice(None)) -> np.ndarray:
        """Smallest admissible ``a`` at ``b`` (m^2/s^2) on the grid points ``sl``, m/s^2."""
        out = np.full(b.shape, -np.inf)
        for l0, l1 in self.lin_lo[:, :, sl]:
            out = np.maximum(out, l0 + l1 * b)
        for a0, c, A, r in self.ell_lo[:, :, sl]:
            rb = r * b
            out = np.maximum(out, a0 - c * b - A * np.sqrt(np.clip(1.0 - rb * rb, 0.0, None)))
        return out

    def mvc(self) -> tuple[np.ndarray, np.ndarray]:
        """Maximum-velocity curve: largest b in [0, cap] with amin(b) <= amax(b), and stages feasible at rest.

        Vectorized bisection over all grid points (assumes the feasible b of a stage is an
        interval containing 0, true for convex stage sets and the power limit).
        """
        cap = self.cap
        zero = np.zeros_like(cap)
        ok0 = self.amin(zero) <= self.amax(zero) + 1e-12
        big = np.where(np.isfinite(cap), cap, 1e12)
        top_ok = self.amin(big) <= self.amax(big) + 1e-12 * (1.0 + np.abs(self.amax(big)))
        lo, hi = zero.copy(), big.copy()
        todo = ok0 & ~top_ok
        if todo.any():
            lo_t, hi_t = lo[todo], hi[todo]
            sl = np.flatnonzero(todo)
            for _ in range(80):
                mid = 0.5 * (lo_t + hi_t)
                good = self.amin(mid, sl) <= self.amax(mid, sl)
                lo_t = np.where(good, mid, lo_t)
                hi_t = np.where(good, hi_t, mid)
            lo[todo] = lo_t
        out = np.where(top_ok, big, lo)
        out = np.where(ok0, out, 0.0)
        return out, ok0
