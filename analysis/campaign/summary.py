"""``summary.json`` of a campaign: written atomically, and the success tally of a robustness campaign.

`SummaryWriter` rewrites the file through `singletrack.analysis.io.save_json` (temp file, fsync,
rename), at most every ``interval_s`` while cases finish and once at the end, so a reader never
sees a half-written summary and a 1000-case campaign does not spend its time writing JSON.

`SuccessTally` counts, per controller, the runs that succeeded (`run_success`: no fall, no wheel
lift, no exception, maximum position error below the limit), with the exact (Clopper-Pearson)
binomial 95 % interval of the rate (`scipy.stats.binomtest(k, n).proportion_ci(0.95, "exact")`),
the failure modes and the distribution of the position errors.  A case whose record is
``"failed"`` (its function raised outside the closed loop, or its worker died twice) counts as an
unsuccessful run of its controller, in the failure mode ``engine_failure``: leaving it out would
raise the success rate of a controller whose runs crash the worker.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from pathlib import Path

from singletrack.analysis.campaign.store import STATUS_DONE, Record

__all__ = ["SummaryWriter", "SuccessTally", "failure_mode", "binomial_ci95", "FAILURE_MODES"]

#: The failure modes of a closed-loop run, from its ``success_reason`` (`failure_mode`).
FAILURE_MODES = ("fall", "wheel_lift", "position_error", "exception", "wall_budget", "other", "engine_failure")


class SummaryWriter:
    """Atomic, throttled writer of one JSON file."""

    def __init__(self, path: str | Path, interval_s: float = 0.5):
        self.path = Path(path)
        self.interval_s = float(interval_s)
        self._last = -math.inf

    def due(self) -> bool:
        """True once ``interval_s`` has passed since the last write (build the summary only then)."""
        return time.monotonic() - self._last >= self.interval_s

    def write(self, summary: dict, *, force: bool = False) -> bool:
        """Write ``summary`` if ``force`` or ``interval_s`` has passed since the last write; True if written."""
        from singletrack.analysis.io import save_json

        now = time.monotonic()
        if not force and now - self._last < self.interval_s:
            return False
        save_json(summary, self.path)
        self._last = now
        return True


def binomial_ci95(successes: int, n: int) -> list[float] | None:
    """Exact (Clopper-Pearson) 95 % interval of a binomial proportion; None for ``n = 0``."""
    if n == 0:
        return None
    from singletrack.analysis.intervals import exact_binomial_ci

    return list(exact_binomial_ci(int(successes), int(n)))


def failure_mode(record: Record) -> str | None:
    """The failure mode of a robustness run (`FAILURE_MODES`), None when it succeeded."""
    if record.status != STATUS_DONE:
        return "engine_failure"
    m = record.metrics
    if m.get("success"):
        return None
    reason = str(m.get("success_reason", ""))
    if reason.startswith("wheel lift"):
        return "wheel_lift"
    if reason.startswith("fell") or reason.startswith("roll"):
        return "fall"
    if reason.startswith("exception"):
        return "exception"
    if reason.startswith("error"):
        return "position_error"
    if reason.startswith("wall-time"):
        return "wall_budget"
    return "other"


def _quantiles(values: list[float]) -> dict | None:
    if not values:
        return None
    import numpy as np

    v = np.asarray(values, dtype=float)
    return {"n": int(v.size), "median": float(np.median(v)), "p90": float(np.quantile(v, 0.9)),
            "max": float(v.max()), "mean": float(v.mean())}


class SuccessTally:
    """Per-controller success counts of a robustness campaign (module docstring).

    ``add(record)`` takes each record once; ``as_dict()`` gives ``success_rate``,
    ``failure_modes`` and ``errors`` keyed by controller.
    """

    def __init__(self, controllers=()):
        self._n: Counter = Counter({c: 0 for c in controllers})
        self._k: Counter = Counter({c: 0 for c in controllers})
        self._modes: dict[str, Counter] = {c: Counter() for c in controllers}
        self._rms: dict[str, list[float]] = {c: [] for c in controllers}
        self._max: dict[str, list[float]] = {c: [] for c in controllers}

    def add(self, record: Record) -> None:
        c = str(record.params.get("controller", "?"))
        self._n[c] += 1
        mode = failure_mode(record)
        if mode is None:
            self._k[c] += 1
        else:
            self._modes.setdefault(c, Counter())[mode] += 1
        for key, store in (("rms_position_error_m", self._rms), ("max_position_error_m", self._max)):
            v = record.metrics.get(key)
            if isinstance(v, (int, float)) and math.isfinite(v):
                store.setdefault(c, []).append(float(v))

    def as_dict(self) -> dict:
        rate = {}
        for c in sorted(self._n):
            n, k = self._n[c], self._k[c]
            rate[c] = {"successes": k, "n": n, "rate": k / n if n else None, "ci95": binomial_ci95(k, n)}
        modes = {c: {m: int(self._modes.get(c, Counter())[m]) for m in FAILURE_MODES} for c in sorted(self._n)}
        errors = {c: {"rms_position_error_m": _quantiles(self._rms.get(c, [])),
                      "max_position_error_m": _quantiles(self._max.get(c, []))} for c in sorted(self._n)}
        return {"success_rate": rate, "failure_modes": modes, "errors": errors}
