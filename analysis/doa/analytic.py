"""The analytic region: the strip (3.11) of the SMC steering balance, ``|phi_g| <= pi/3``."""

from __future__ import annotations

import math
import time

import numpy as np

from singletrack.analysis.doa.region import Region, check_options, grid_area
from singletrack.analysis.doa.systems import ClosedLoop
from singletrack.errors import ConfigError
from singletrack.status import SolveStatus

__all__ = ["analytic_region"]


def analytic_region(system: ClosedLoop, **kw) -> Region:
    """The strip (3.11) on the simplified bicycle (3.8): where the SMC (3.9) steers unsaturated.

    Parameters
    ----------
    system : ClosedLoop
        A `smc_closed_loop` system (its ``info`` holds the gains ``K``, ``lam``).
    n_grid : int, optional
        Grid points per axis for the area and the boundary (default 401).

    Returns
    -------
    Region
        ``contains`` is the exact test ``|phi_g(x)| <= pi/3`` with phi_g of (3.11).
    """
    if "K" not in system.info:
        raise ConfigError(f"estimate_region(method='analytic'): system {system.name!r} has no SMC gains; "
                          "accepted: a smc_closed_loop system")
    from singletrack.models.stationary_bicycle import stationary_bicycle

    check_options("analytic", kw, {"n_grid"})
    t0 = time.perf_counter()
    K, lam = system.info["K"], system.info["lam"]
    m = stationary_bicycle(form="simplified")

    def strip(X):
        X = np.atleast_2d(np.asarray(X, dtype=float))
        out = m.outputs(X, np.zeros((X.shape[0], 1)))
        f1, f2 = np.atleast_1d(out["f1"]), np.atleast_1d(out["f2"])
        num = -K / lam * X[:, 0] - (1 / lam + K) * X[:, 1] - f1                     # (3.11)
        return np.abs(num / f2) <= math.pi / 3

    n = int(kw.get("n_grid", 401))
    lo, hi = system.box
    area, _, _, bnd = grid_area(strip, lo, hi, n)
    return Region("analytic", system.name, strip, bnd, area, False, {"equation": "(3.11)", "grid": n},
                  status=SolveStatus.SOLVED, message=f"strip (3.11) of K = {K:g}, lam = {lam:g} on a {n} x {n} grid",
                  solve_time_s=time.perf_counter() - t0)
