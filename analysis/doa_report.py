"""``singletrack doa``: run one DOA method on one system and write ``region.json`` (+ a figure)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from singletrack.analysis.doa import estimate_region, smc_closed_loop, van_der_pol
from singletrack.analysis.io import save_json
from singletrack.errors import ConfigError

__all__ = ["doa_cli", "SYSTEMS"]

SYSTEMS = ("stationary-bicycle", "van-der-pol")


def doa_cli(args) -> int:
    """Entry point for ``singletrack doa`` (argparse namespace with system, method, out, K, lam).

    Returns 0 on success. gyro-bicycle and rider-bicycle are not wired yet (ConfigError).
    """
    if args.system == "van-der-pol":
        system = van_der_pol()
    elif args.system == "stationary-bicycle":
        system = smc_closed_loop(K=getattr(args, "K", 20.0), lam=getattr(args, "lam", 1.0),
                                 box=(math.radians(3), 0.1))
    else:
        raise ConfigError(f"doa --system {args.system!r}; accepted: {list(SYSTEMS)}")
    t = time.perf_counter()
    r = estimate_region(system, args.method)
    wall = time.perf_counter() - t
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save_json({"system": args.system, "controller": system.info.get("controller", ""),
                                    "method": r.method, "area": r.area, "certified": r.certified,
                                    "wall_time_s": wall, "samples": np.asarray(r.boundary).tolist(),
                                    "statistics": {k: v for k, v in r.statistics.items() if k != "V"}}, out / "region.json")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    b = np.asarray(r.boundary)
    if b.size:
        ax.plot(b[:, 0], b[:, 1], ".", ms=2)
    ax.set_xlabel(system.state_names[0]); ax.set_ylabel(system.state_names[1])
    ax.set_title(f"{args.system}: {r.method}, area {r.area:.4g}")
    fig.savefig(out / "region.png", dpi=120)
    plt.close(fig)
    return 0
