"""Case functions: pure functions ``(params, seed) -> metrics`` that run on the workers.

* `closed_loop_case`: one closed-loop run of the comparison (`singletrack.analysis.compare.run_case`)
  under one perturbed plant (mass, CoG height and tire-stiffness factors, measurement delay,
  noise factor); a run that does not succeed keeps its trajectory (NetCDF) and the solvers'
  C-level output as artifacts of its record.
* `probe_case`: a trivial case with a known answer (sleep or spin for a given time, optionally
  raise or kill its worker) for the engine's tests and its overhead benchmark.

What a worker reuses
--------------------
A worker process runs many cases.  `closed_loop_case` takes the plant model, the reference and
the controller from the worker's `SolverCache` (`singletrack.analysis.campaign.solvers`: a worker
plugin registered by the campaign, keyed by scenario, controller and the options that shape it)
and `simulate` resets the controller per case, so the NMPC's CasADi graph (~0.4-0.7 s) is built
once per worker instead of once per case; the record's ``controller_reused`` says which.
`compare_options` is cached per configuration (``functools.lru_cache`` of immutable options), and
the solvers' compiled C code is cached by `singletrack.codegen.compile_function` (on disk, loaded
once per worker).  Outside a worker (a direct call) nothing is reused: the case builds its own.
"""

from __future__ import annotations

import functools
import io
import math
import os
import tempfile
import time
import warnings
from pathlib import Path

from singletrack.analysis.campaign.engine import CaseOutput
from singletrack.analysis.campaign.solvers import worker_solvers
from singletrack.errors import ConfigError

__all__ = ["closed_loop_case", "probe_case", "compare_options", "probe_value", "dataset_bytes", "load_dataset_bytes"]


# --------------------------------------------------------------------------- probe
def probe_value(params: dict, seed: int) -> float:
    """The metric `probe_case` returns: a closed form of the parameters and seed (for exact checks)."""
    return math.sin(1.0 + seed) + float(params.get("x", 0.0)) ** 2


def probe_case(params: dict, seed: int) -> dict:
    """A case with a known answer.

    Parameters (all optional): ``x`` (float), ``work_s`` (s spent in the case), ``spin`` (bool: burn CPU
    instead of sleeping), ``fail`` (raise `RuntimeError`), ``die`` (``os._exit`` the worker process),
    ``die_once`` (a file path: kill the worker if the file is absent, after creating it; the retry then
    succeeds).  Returns ``{"value": probe_value(params, seed), "x": x}``.
    """
    marker = params.get("die_once")
    if marker and not os.path.exists(marker):
        Path(marker).touch()
        os._exit(3)
    if params.get("die"):
        os._exit(3)
    work = float(params.get("work_s", 0.0))
    if work > 0:
        if params.get("spin"):
            t_end = time.process_time() + work
            acc = 0.0
            while time.process_time() < t_end:
                acc += math.sqrt(acc + 1.0)
        else:
            time.sleep(work)
    if params.get("fail"):
        raise RuntimeError(f"probe case asked to fail (x = {params.get('x')})")
    return {"value": probe_value(params, seed), "x": float(params.get("x", 0.0))}


# --------------------------------------------------------------------------- closed loop
@functools.lru_cache(maxsize=32)
def compare_options(nmpc_horizon: int | None, max_run_wall_s: float | None):
    """The `CompareOptions` of a campaign's closed loops (cached per configuration on each worker).

    The comparison's defaults (RK4 at 5 ms with 2 substeps, 50 Hz control, the fall rule at 60 deg,
    success below 5 m of error); ``nmpc_horizon`` replaces the NMPC's horizon (20 is the quick set's).
    """
    from dataclasses import replace

    from singletrack.analysis.compare import CompareOptions

    o = CompareOptions(save_datasets=False, max_run_wall_s=max_run_wall_s)
    if nmpc_horizon is not None:
        o = replace(o, nmpc=replace(o.nmpc, horizon=int(nmpc_horizon)))
    return o


def dataset_bytes(ds) -> bytes:
    """An `xarray.Dataset` as NetCDF-4 bytes (attributes made storable by `netcdf_safe`).

    Inside a dask worker xarray would guard the write with a distributed lock named after the
    target, which a `BytesIO` cannot name; the synchronous scheduler makes it a local lock.
    """
    import dask

    from singletrack.analysis.io import netcdf_safe

    buf = io.BytesIO()
    with dask.config.set(scheduler="synchronous"):
        netcdf_safe(ds).to_netcdf(buf, engine="h5netcdf")
    return buf.getvalue()


def load_dataset_bytes(data: bytes):
    """The dataset of `dataset_bytes`, loaded into memory."""
    import xarray as xr

    with xr.open_dataset(io.BytesIO(data), engine="h5netcdf", decode_times=False) as ds:
        return ds.load()


_CLOSED_LOOP_KEYS = {"scenario", "controller", "t_final", "m", "h_b", "tire_stiffness", "delay", "noise",
                     "sample", "nmpc_horizon", "max_run_wall_s", "keep_trajectory"}


def closed_loop_case(params: dict, seed: int) -> CaseOutput:
    """One closed-loop run of `run_case` under a perturbed plant.

    Parameters
    ----------
    params : dict
        ``scenario``, ``controller``, ``t_final`` (s); the factors ``m``, ``h_b``, ``tire_stiffness``
        (of the plant's parameters; the prediction models keep the nominal ones), ``delay`` (s, a
        multiple of the 5 ms plant step), ``noise`` (factor of the §2.6.3 standard deviations);
        optional ``sample`` (index, informative), ``nmpc_horizon``, ``max_run_wall_s``,
        ``keep_trajectory`` (``"failures"`` (default), ``"all"``, ``"none"``).
    seed : int
        The measurement-noise seed.

    Returns
    -------
    CaseOutput
        The metrics of `run_case` (``success``, ``success_reason``, errors, solver statistics, ...),
        ``codegen_fallbacks`` (warnings of
        `singletrack.codegen.compile_function` while this case built its controller: its C code then
        runs in CasADi's VM) and, for a run that did not succeed, the artifacts ``trajectory.nc`` and
        ``solver_output.log``.
    """
    from singletrack.analysis.compare import TIRE_ALIAS, RobustnessCase, run_case

    unknown = set(params) - _CLOSED_LOOP_KEYS
    if unknown:
        raise ConfigError(f"closed_loop_case params {sorted(unknown)}; accepted: {sorted(_CLOSED_LOOP_KEYS)}")
    keep = params.get("keep_trajectory", "failures")
    if keep not in ("failures", "all", "none"):
        raise ConfigError(f"keep_trajectory = {keep!r}; accepted: 'failures', 'all', 'none'")
    case = RobustnessCase(
        f"sample-{params.get('sample', 0)}",
        (("m", params.get("m", 1.0)), ("h_b", params.get("h_b", 1.0)), (TIRE_ALIAS, params.get("tire_stiffness", 1.0))),
        measurement_delay=float(params.get("delay", 0.0)), noise_scale=float(params.get("noise", 1.0)))
    options = compare_options(params.get("nmpc_horizon"), params.get("max_run_wall_s"))
    with tempfile.TemporaryDirectory(prefix="singletrack-case-") as tmp:
        log = Path(tmp) / "solver_output.log"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            result = run_case(params["scenario"], params["controller"], case, seed=seed, options=options,
                              t_final=float(params["t_final"]), native_log=log, solvers=worker_solvers())
        solver_log = log.read_bytes() if log.exists() else b""
    metrics = dict(result.metrics)
    # a controller built in this case whose C code could not be compiled runs in CasADi's VM (slower steps)
    metrics["codegen_fallbacks"] = sum("compile_function" in str(w.message) for w in caught)
    artifacts = {}
    if keep == "all" or (keep == "failures" and not metrics.get("success")):
        if result.dataset is not None:
            try:
                artifacts["trajectory.nc"] = dataset_bytes(result.dataset)
            except Exception as exc:  # the run's metrics matter more than its trajectory: keep them
                metrics["trajectory_error"] = f"{type(exc).__name__}: {exc}"[:300]
        if solver_log:
            artifacts["solver_output.log"] = solver_log
    return CaseOutput(metrics, artifacts)
