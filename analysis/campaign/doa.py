"""DOA sampling as a campaign: the initial states split into chunks, each chunk one case (issue 17).

Chunk ``i`` of a campaign with seed ``K`` holds ``n_i`` initial states drawn uniformly in the
system's analysis box from ``numpy.random.default_rng([K, i])`` (so a chunk does not depend on
how many others there are, and a resumed campaign redraws nothing).  Its case simulates them
(`DoaSystem.classify`: for the systems of `singletrack.analysis.doa.systems`,
`singletrack.analysis.doa.sampling.simulate_batch` and the system's distance to its attractor)
and returns the counts; the initial states, final states and converged flags go beside the
record as the artifact ``samples.npz``.  `assemble_region` puts the chunks back together: the
converged fraction with its exact binomial 95 % interval (Clopper-Pearson, as
`sampling_region` gives for random samples), the area as fraction x box volume, and the
nearest-sample membership test of `singletrack.analysis.doa.sampling.nearest_sample_region`.

The registry
------------
`DOA_SYSTEMS` maps a system name to a `DoaSystem`: how to build the system (``build()``, once per
worker through the worker's `SolverCache`), how to classify a chunk of initial states, and the
default horizon, step and tolerance.  ``register_doa_system(DoaSystem(...))`` adds one; the case
function dispatches on the name, and `run_doa_campaign` hands the entry to every worker (a worker
plugin), so a system registered at run time in the driver runs on a cluster too.

The moving motorcycle
---------------------
``motorcycle-eic`` and ``motorcycle-nmpc`` (`motorcycle_doa_system`): the closed-loop DOA of EIC or
NMPC on the Ch.2 motorcycle running straight at `MOTORCYCLE_SPEED` (12 m/s), the initial states
``(phi_b, dphi_b)`` in deg and deg/s drawn uniformly in the controller's box
(`singletrack.analysis.doa_motorcycle.BOXES`), each sample one run of
`singletrack.analysis.doa.closed_loop.doa_case`, converged by its rule (`SUCCESS_RULE`: back within
``tol`` deg of upright for the last 0.5 s of ``t_final``, no fall, no wheel lift).
``motorcycle_doa_system(controller, speed)`` makes the entry at another speed.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin

from singletrack._validate import integer, nonnegative, one_of, positive
from singletrack.analysis.campaign.engine import DEFAULT_CONNECT_TIMEOUT_S, CampaignResult, CaseOutput, run_campaign
from singletrack.analysis.campaign.report import campaign_report
from singletrack.analysis.campaign.solvers import SolverCachePlugin, worker_solvers
from singletrack.analysis.campaign.spec import Case
from singletrack.analysis.campaign.store import STATUS_DONE, STORE_NAME, RecordStore
from singletrack.analysis.campaign.summary import binomial_ci95
from singletrack.errors import ConfigError

__all__ = ["DoaSystem", "DOA_SYSTEMS", "register_doa_system", "closed_loop_classifier", "doa_cases",
           "MotorcycleClosedLoop", "motorcycle_classifier", "motorcycle_doa_system", "MOTORCYCLE_SPEED",
           "doa_chunk_case", "DoaTally", "assemble_region", "run_doa_campaign", "DEFAULT_CHUNK"]

#: Initial states per case: ~0.1-1 s of simulation per chunk on these systems (a few cases per
#: worker keep both cores busy without the engine's ~10 ms per case mattering).
DEFAULT_CHUNK = 256


@dataclass(frozen=True)
class DoaSystem:
    """One entry of the DOA registry.

    Attributes
    ----------
    name : str
    build : callable () -> object
        The system (built once per worker).  It must have ``state_names`` (n,) and ``box``
        ``(lower, upper)``, arrays of shape (n,), in state units.
    classify : callable (system, X0, t_final, dt, tol) -> (XT, converged)
        ``X0`` shape (m, n); returns the final states (m, n) and the converged flags (m,) bool.
    t_final, dt, tol : float
        Default horizon (s), step (s) and convergence threshold (state units).
    info : dict
        Shown in the campaign's settings; ``info["success_rule"]`` replaces the default rule's text.
    chunk : int, optional
        Initial states per case by default (None: `DEFAULT_CHUNK`).
    """

    name: str
    build: Callable[[], object]
    classify: Callable
    t_final: float
    dt: float
    tol: float
    info: dict = field(default_factory=dict)
    chunk: int | None = None


def closed_loop_classifier(system, X0: np.ndarray, t_final: float, dt: float, tol: float):
    """``(XT, converged)`` of a `ClosedLoop`: `simulate_batch`, then ``d(x(T)) <= tol`` (as `sampling_region`)."""
    from singletrack.analysis.doa.sampling import simulate_batch

    XT = simulate_batch(system, X0, t_final, dt)
    if system.distance is not None:
        dist = np.array(system.distance.map(XT.shape[0])(XT.T)).ravel()
    else:
        dist = np.max(np.abs(XT - system.equilibrium), axis=1)
    return XT, np.all(np.isfinite(XT), axis=1) & (dist <= tol)


def _builder(name: str) -> Callable[[], object]:
    def build():
        from singletrack.analysis.doa_report import build_system

        return build_system(name, "sampling")

    return build


def _register_defaults() -> dict:
    # the sampling settings of `singletrack doa --method sampling` (doa_report: horizon long enough for
    # the slowest mode, step stable for the fastest); copied so that planning imports no CasADi
    defaults = {"stationary-bicycle": (8.0, 2e-3, 1e-4), "gyro-bicycle": (60.0, 5e-3, math.radians(0.5)),
                "rider-bicycle": (15.0, 5e-3, 1e-3), "van-der-pol": (12.0, 0.02, 0.05)}
    return {n: DoaSystem(n, _builder(n), closed_loop_classifier, *v) for n, v in defaults.items()}


#: Straight-running speed of the registered motorcycle DOAs, m/s (one of the two speeds of
#: docs/reproduction.md's motorcycle DOA, inside `closed_loop.speed_range`).
MOTORCYCLE_SPEED = 12.0
#: Initial states per case of the motorcycle: one 5 s closed loop takes ~0.2 s (EIC) to ~2 s (NMPC).
MOTORCYCLE_CHUNK = 8


class MotorcycleClosedLoop:
    """The moving motorcycle under ``controller`` at ``speed`` (m/s), for `motorcycle_classifier`.

    ``state_names = ("phi_b", "dphi_b")`` (deg, deg/s); ``box`` the controller's perturbation box
    (`singletrack.analysis.doa_motorcycle.BOXES`).
    """

    state_names = ("phi_b", "dphi_b")

    def __init__(self, controller: str, speed: float):
        from singletrack.analysis.doa_motorcycle import BOXES

        self.controller, self.speed = controller, float(speed)
        a, b = BOXES[controller]
        self.box = (np.array([-a, -b]), np.array([a, b]))


def motorcycle_classifier(system: MotorcycleClosedLoop, X0: np.ndarray, t_final: float, dt: float, tol: float):
    """``(XT, converged)``: one `doa_case` per row of ``X0`` (deg, deg/s), ``tol`` in deg.

    ``XT[:, 0]`` is the final roll (deg), ``XT[:, 1]`` the final roll rate (deg/s); NaN where the run
    raised.  ``converged`` is `doa_case`'s ``success``.
    """
    from singletrack.analysis.doa.closed_loop import doa_case

    XT = np.full((X0.shape[0], 2), np.nan)
    ok = np.zeros(X0.shape[0], dtype=bool)
    for k, (phi0, dphi0) in enumerate(np.asarray(X0, dtype=float)):
        r = doa_case({"controller": system.controller, "speed": system.speed, "phi0_deg": float(phi0),
                      "dphi0_deg_s": float(dphi0), "t_final": t_final, "dt": dt, "tol_deg": tol})
        ok[k] = bool(r["success"])
        if r["final_roll_deg"] is not None:
            XT[k] = r["final_roll_deg"], r["final_roll_rate_deg_s"]
    return XT, ok


def motorcycle_doa_system(controller: str, speed: float = MOTORCYCLE_SPEED, name: str | None = None) -> DoaSystem:
    """The `DoaSystem` of the motorcycle's closed loop (module docstring); ``name`` default
    ``motorcycle-<controller>`` at `MOTORCYCLE_SPEED`, else ``motorcycle-<controller>-v<speed>``."""
    from singletrack.analysis.doa.closed_loop import CONTROLLERS, DEFAULTS, SUCCESS_RULE, check_speed

    one_of("controller", controller, CONTROLLERS)
    # check_speed imports the model (CasADi) for v_eps: the registered default speed is inside the range
    speed = float(speed) if speed == MOTORCYCLE_SPEED else check_speed(speed)
    if name is None:
        name = f"motorcycle-{controller}" + ("" if speed == MOTORCYCLE_SPEED else f"-v{speed:g}")

    def build():
        return MotorcycleClosedLoop(controller, speed)

    return DoaSystem(name, build, motorcycle_classifier, DEFAULTS["t_final"], DEFAULTS["dt"], DEFAULTS["tol_deg"],
                     info={"controller": controller, "speed_m_s": speed, "state_units": ["deg", "deg/s"],
                           "success_rule": SUCCESS_RULE}, chunk=MOTORCYCLE_CHUNK)


#: System name -> `DoaSystem` (module docstring).
DOA_SYSTEMS: dict[str, DoaSystem] = _register_defaults()
DOA_SYSTEMS.update({f"motorcycle-{c}": motorcycle_doa_system(c) for c in ("eic", "nmpc")})


def register_doa_system(entry: DoaSystem) -> None:
    """Add ``entry`` to `DOA_SYSTEMS` (a `ConfigError` if its name is taken)."""
    if not isinstance(entry, DoaSystem):
        raise ConfigError(f"entry of type {type(entry).__name__}; accepted: DoaSystem")
    if entry.name in DOA_SYSTEMS:
        raise ConfigError(f"DOA system {entry.name!r} is registered already; accepted: a new name")
    DOA_SYSTEMS[entry.name] = entry


def doa_cases(system: str, samples: int, seed: int, *, chunk: int | None = None, t_final: float | None = None,
              dt: float | None = None, tol: float | None = None) -> list[Case]:
    """The chunks of a DOA campaign: ``ceil(samples / chunk)`` cases with ids ``<system>/<i>``.

    ``chunk``, ``t_final``, ``dt``, ``tol`` default to the system's (`DoaSystem`); validated here, before
    anything runs.
    """
    if system not in DOA_SYSTEMS:
        raise ConfigError(f"system = {system!r}; accepted: {', '.join(DOA_SYSTEMS)}")
    entry = DOA_SYSTEMS[system]
    samples = integer("samples", samples, minimum=1)
    seed = integer("seed", seed, minimum=0)
    chunk = integer("chunk", chunk if chunk is not None else (entry.chunk or DEFAULT_CHUNK), minimum=1)
    t_final = positive("t_final", entry.t_final if t_final is None else t_final, unit="s")
    dt = positive("dt", entry.dt if dt is None else dt, unit="s")
    if dt > t_final:
        raise ConfigError(f"dt = {dt!r} s > t_final = {t_final!r} s; accepted: dt <= t_final")
    tol = positive("tol", entry.tol if tol is None else tol)
    n_chunks = -(-samples // chunk)
    width = max(4, len(str(n_chunks - 1)))
    cases = []
    for i in range(n_chunks):
        n = min(chunk, samples - i * chunk)
        cases.append(Case(f"{system}/{i:0{width}d}", {"system": system, "chunk": i, "n": n, "t_final": t_final,
                                                       "dt": dt, "tol": tol}, seed))
    return cases


def chunk_states(box, seed: int, chunk: int, n: int) -> np.ndarray:
    """The ``n`` initial states of chunk ``chunk``: uniform in ``box`` from ``default_rng([seed, chunk])``, (n, dim)."""
    lo, hi = (np.asarray(b, dtype=float) for b in box)
    rng = np.random.default_rng([int(seed), int(chunk)])
    return lo + rng.random((int(n), lo.size)) * (hi - lo)


def doa_chunk_case(params: dict, seed: int) -> CaseOutput:
    """One chunk (module docstring): metrics ``n``, ``converged``, ``fraction``, ``state_names``, ``box``;
    artifact ``samples.npz`` (``X0``, ``XT``, ``converged``)."""
    name = params["system"]
    if name not in DOA_SYSTEMS:
        raise ConfigError(f"system = {name!r}; accepted: {', '.join(DOA_SYSTEMS)}")
    entry = DOA_SYSTEMS[name]
    cache = worker_solvers()
    system = cache.get(("doa", name), entry.build)[0] if cache is not None else entry.build()
    X0 = chunk_states(system.box, seed, params["chunk"], params["n"])
    XT, ok = entry.classify(system, X0, float(params["t_final"]), float(params["dt"]), float(params["tol"]))
    ok = np.asarray(ok, dtype=bool)
    buf = io.BytesIO()
    np.savez_compressed(buf, X0=X0, XT=np.asarray(XT, dtype=float), converged=ok)
    metrics = {"system": name, "n": int(ok.size), "converged": int(ok.sum()), "fraction": float(ok.mean()),
               "state_names": list(system.state_names), "box": [list(map(float, b)) for b in system.box]}
    return CaseOutput(metrics, {"samples.npz": buf.getvalue()})


class DoaTally:
    """Summary keys of a DOA campaign: ``success_rate`` (per system: converged samples of all, exact ci95)
    and ``region`` (``area``, ``area_ci95``, ``box_volume``)."""

    def __init__(self, system: str):
        self.system = system
        self.k = 0
        self.n = 0
        self.volume: float | None = None

    def add(self, record) -> None:
        if record.status != STATUS_DONE:
            return  # a failed chunk has no samples: the region is estimated from the others (cases_failed says so)
        self.k += int(record.metrics["converged"])
        self.n += int(record.metrics["n"])
        lo, hi = (np.asarray(b, dtype=float) for b in record.metrics["box"])
        self.volume = float(np.prod(hi - lo))

    def as_dict(self) -> dict:
        ci = binomial_ci95(self.k, self.n)
        rate = {"successes": self.k, "n": self.n, "rate": self.k / self.n if self.n else None, "ci95": ci}
        region = {"area": rate["rate"] * self.volume if self.n and self.volume is not None else None,
                  "area_ci95": [c * self.volume for c in ci] if ci and self.volume is not None else None,
                  "box_volume": self.volume}
        return {"success_rate": {self.system: rate}, "region": region}


def assemble_region(out: str | Path):
    """The region of the DOA campaign in ``out``, from its records (module docstring).

    Returns
    -------
    singletrack.analysis.doa.region.Region
        ``method = "sampling"``; ``statistics`` as `sampling_region`'s plus ``chunks`` and
        ``fraction_ci95`` exact (Clopper-Pearson).
    """
    from singletrack.analysis.doa.region import Region
    from singletrack.analysis.doa.sampling import nearest_sample_region
    from singletrack.status import SolveStatus

    with RecordStore(Path(out) / STORE_NAME) as store:
        records = [r for r in store.records() if r.status == STATUS_DONE]
        if not records:
            raise ConfigError(f"out = {str(out)!r} holds no finished DOA chunk; accepted: a DOA campaign directory")
        parts = [np.load(io.BytesIO(store.artifact(r.case_id, "samples.npz"))) for r in records]
    X0 = np.concatenate([p["X0"] for p in parts])
    ok = np.concatenate([p["converged"] for p in parts]).astype(bool)
    m = records[0].metrics
    lo, hi = (np.asarray(b, dtype=float) for b in m["box"])
    vol = float(np.prod(hi - lo))
    N, k = int(ok.size), int(ok.sum())
    ci = binomial_ci95(k, N)
    member, boundary = nearest_sample_region(X0, ok, lo, hi)
    p = records[0].params
    stats = {"n_samples": N, "n_converged": k, "fraction": k / N, "fraction_ci95": ci,
             "area_ci95": [c * vol for c in ci], "grid": False, "t_final": p["t_final"], "dt": p["dt"],
             "tol": p["tol"], "chunks": len(records), "state_names": m["state_names"], "box": m["box"]}
    return Region("sampling", m["system"], member, boundary, k / N * vol, False, stats, status=SolveStatus.SOLVED,
                  message=f"{k} of {N} samples within tol = {p['tol']:g} of the attractor after {p['t_final']:g} s "
                          f"({len(records)} chunks)",
                  solve_time_s=float(sum(r.wall_time_s or 0.0 for r in records)))


class _RegistryPlugin(WorkerPlugin):
    """Worker plugin: puts the campaign's `DoaSystem` into the worker's `DOA_SYSTEMS` (a system
    registered at run time exists in the driver only; dask pickles the entry with cloudpickle)."""

    name = "singletrack-doa-registry"

    def __init__(self, entry: DoaSystem):
        self.entry = entry

    def setup(self, worker) -> None:
        DOA_SYSTEMS.setdefault(self.entry.name, self.entry)


def run_doa_campaign(system: str, samples: int, seed: int, out: str | Path, *, chunk: int | None = None,
                     t_final: float | None = None, dt: float | None = None, tol: float | None = None,
                     workers: int | None = None, scheduler: str | None = None, resume: bool = False,
                     progress: bool = False, connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S) -> CampaignResult:
    """Plan (`doa_cases`) and run a DOA sampling campaign into ``out``; ``summary.json`` as `DoaTally`,
    ``report.html`` (`singletrack.analysis.campaign.report`)."""
    nonnegative("connect_timeout_s", connect_timeout_s, unit="s")
    cases = doa_cases(system, samples, seed, chunk=chunk, t_final=t_final, dt=dt, tol=tol)
    p = cases[0].params
    entry = DOA_SYSTEMS[system]
    settings = {"campaign": "doa", "system": system, "samples": samples, "seed": seed, "chunk": p["n"],
                "t_final_s": p["t_final"], "dt_s": p["dt"], "tol": p["tol"],
                "sampling": "uniform in the analysis box, chunk i from default_rng([seed, i])",
                "success_rule": "distance to the attractor <= tol at t_final (a finite final state)",
                **{k: v for k, v in entry.info.items() if isinstance(v, (str, int, float, list))}}
    result = run_campaign(doa_chunk_case, cases, out, workers=workers, scheduler=scheduler, resume=resume,
                          tally=DoaTally(system), progress=progress, connect_timeout_s=connect_timeout_s,
                          extra_summary={"settings": settings}, preload=("singletrack.analysis.doa",),
                          worker_plugins=(_RegistryPlugin(entry), SolverCachePlugin()))
    campaign_report(out)
    return result
