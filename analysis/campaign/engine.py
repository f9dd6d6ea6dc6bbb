"""Run a campaign's cases on dask.distributed and commit each record to the store as it completes.

How a campaign runs
-------------------
1. The driver (the process calling `run_campaign`) opens the store (`RecordStore`) in the output
   directory, records the plan (the case list and its fingerprint) on the first run, and, with
   ``resume=True``, drops every case the store already holds.
2. It connects to dask: a `distributed.LocalCluster` by default, with ``workers`` worker
   processes (default: the machine's cores) of one thread each, since CasADi's solvers are
   single-threaded; or an existing scheduler at ``scheduler="tcp://HOST:8786"``.
3. It keeps a window of tasks in flight.  By default each task is a *chunk* of cases
   (`singletrack.analysis.campaign.chunks`): as many as take about ``target_task_s`` (0.5 s) by
   the case times measured so far, fewer near the end, one when cases are long.  The worker runs
   the chunk's cases in order and streams each record to the driver as its case ends; the driver
   commits each record (one transaction) and only then counts the case done.  A SIGKILL at any
   moment leaves every committed record whole and no half record: a resume re-runs exactly the
   cases without a record (at most the window's chunks).  ``chunking=False`` runs one task per
   case whose result is its record (the engine before chunks, kept for the benchmark).
4. A case function that raises gives a ``"failed"`` record with its traceback; the campaign
   (and the rest of its chunk) goes on.  A worker that dies mid-case (segfault, OOM,
   ``os._exit``): the case is run once more, alone, then recorded as failed with the
   `KilledWorker` error; the chunk's cases after it are re-queued (``Record.attempts`` counts the
   runs).  With chunks the engine counts the deaths itself and sets the local cluster's
   ``distributed.scheduler.allowed-failures`` to 0; without, dask retries
   (``allowed-failures = 1``).  On an external scheduler started with
   ``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=0`` the rule is the same; with ``a > 0`` dask
   re-runs a lost task ``a`` times before the engine's own retry.

Case functions
--------------
``fn(params: dict, seed: int) -> dict`` (the metrics, JSON values) or a `CaseOutput` (metrics plus
artifacts: bytes stored beside the record).  It must be importable on the workers (a module-level
function of an installed package: dask pickles it by reference) and pure in its parameters.
Expensive set-up a worker can reuse (built solvers) goes in the worker's own cache: pass
``worker_plugins=(SolverCachePlugin(),)`` and call `worker_solvers` in the case function
(`singletrack.analysis.campaign.solvers`); the worker process lives for the whole campaign.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.metadata
import itertools
import logging
import os
import socket
import time
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

from singletrack._validate import integer, positive
from singletrack.analysis.campaign.chunks import DEFAULT_MAX_CHUNK, DEFAULT_TARGET_TASK_S, ChunkDriver, ChunkSizer
from singletrack.analysis.campaign.spec import Case, cases_fingerprint
from singletrack.analysis.campaign.store import STATUS_DONE, STATUS_FAILED, STORE_NAME, Record, RecordStore
from singletrack.analysis.campaign.summary import SummaryWriter
from singletrack.errors import ConfigError

__all__ = ["CaseOutput", "CampaignResult", "execute", "connect", "run_campaign", "fn_name",
           "DEFAULT_WINDOW_PER_THREAD", "DEFAULT_CHUNK_WINDOW_PER_THREAD", "DEFAULT_CONNECT_TIMEOUT_S",
           "LOCAL_CLUSTER_CONFIG"]

#: Cases in flight per worker thread without chunks: one running, one or two queued on its worker, so
#: a worker never waits on the driver between cases, and a kill of the driver loses at most this many.
DEFAULT_WINDOW_PER_THREAD = 3
#: Chunks in flight per worker thread: one running, one queued on its worker.
DEFAULT_CHUNK_WINDOW_PER_THREAD = 2
#: Seconds to wait for an external scheduler before `ConfigError`.
DEFAULT_CONNECT_TIMEOUT_S = 10.0
#: dask settings of the local cluster (an external one keeps its own).  Dask's defaults sample every
#: worker's stacks every 10 ms for the dashboard's profile (a thread in the worker process that takes
#: the GIL: its CPU is the case's), poll each worker's memory every 100 ms from its nanny and the
#: system every 0.5 s (both in the driver's process); idle, measured: ~4 % of a core per worker and
#: 4-6 % in the driver, on the 2 cores the workers use.  A campaign reads none of it; the memory
#: monitor that restarts a worker past its memory limit stays on, once a second.
#: The scheduler's logs keep 16 entries per topic, not 1000: the record events of a chunked campaign
#: (`singletrack.analysis.campaign.chunks`) would otherwise stay in the driver's memory.
LOCAL_CLUSTER_CONFIG = {"distributed.worker.profile.enabled": False,
                        "distributed.worker.memory.monitor-interval": "1s",
                        "distributed.admin.system-monitor.interval": "2s",
                        "distributed.admin.low-level-log-length": 16}

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CaseOutput:
    """What a case function may return instead of a plain metrics dict.

    Attributes
    ----------
    metrics : dict
        JSON values (numpy scalars and arrays are converted).
    artifacts : dict of str -> bytes
        Stored with the record in the same transaction (e.g. a NetCDF trajectory).
    """

    metrics: dict
    artifacts: dict = field(default_factory=dict)


def fn_name(fn: Callable) -> str:
    """``module:qualname`` of a case function."""
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"


@functools.lru_cache(maxsize=1)
def _version() -> str:
    # importlib.metadata scans the installed distributions: ~1 ms per call, once per worker is enough
    try:
        return importlib.metadata.version("singletrack")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _worker_name() -> str:
    name = f"{socket.gethostname()}:{os.getpid()}"
    try:
        from distributed import get_worker

        return f"{name} {get_worker().address}"
    except (ImportError, ValueError):  # not inside a dask worker (called directly)
        return name


def execute(fn: Callable, case: Case) -> Record:
    """Run one case on the current process (a dask worker) and return its record; never raises for the case."""
    from singletrack.analysis.io import to_jsonable

    t0, c0 = time.perf_counter(), time.process_time()
    try:
        out = fn(dict(case.params), case.seed)
        if isinstance(out, CaseOutput):
            metrics, artifacts = out.metrics, dict(out.artifacts)
        else:
            metrics, artifacts = out, {}
        metrics = to_jsonable(dict(metrics))
        status, tb = STATUS_DONE, ""
    except Exception:  # the case failed, the campaign goes on: the record keeps the traceback
        metrics, artifacts, status, tb = {}, {}, STATUS_FAILED, traceback.format_exc()
    return Record(case.case_id, fn_name(fn), case.params, case.seed, status, metrics,
                  time.perf_counter() - t0, time.process_time() - c0, _worker_name(), _version(), tb, artifacts)


# --------------------------------------------------------------------------- cluster
class _Preload(WorkerPlugin):
    """Worker plugin: import ``modules`` when a worker starts (and on workers that join later).

    The numerics take seconds to import; without it the first case on each worker pays them
    inside its timed ``wall_time_s``.
    """

    name = "singletrack-preload"

    def __init__(self, modules: tuple[str, ...]):
        self.modules = tuple(modules)

    def setup(self, worker) -> None:
        import importlib

        for m in self.modules:
            importlib.import_module(m)


@contextlib.contextmanager
def connect(workers: int | None = None, scheduler: str | None = None, *,
            timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S, cluster_config: dict | None = None,
            allowed_failures: int = 1) -> Iterator:
    """A `distributed.Client`: on a new `LocalCluster` of ``workers`` single-thread processes, or on ``scheduler``.

    ``cluster_config``: dask settings of the local cluster (default `LOCAL_CLUSTER_CONFIG`; ``{}``
    keeps dask's defaults).  ``allowed_failures``: the local scheduler's retries of a task whose
    worker died (0 when the engine counts them itself, with chunks).

    Raises
    ------
    ConfigError
        ``scheduler`` unreachable within ``timeout_s``; ``workers`` not a positive integer.
    """
    import dask
    from distributed import Client, LocalCluster

    timeout_s = positive("timeout_s", timeout_s, unit="s")
    if scheduler:
        try:
            client = Client(scheduler, timeout=timeout_s)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"scheduler = {scheduler!r} did not answer within {timeout_s:g} s ({exc}); "
                              "accepted: the address of a running dask scheduler, e.g. tcp://HOST:8786") from exc
        try:
            yield client
        finally:
            client.close()
        return
    n = integer("workers", workers if workers is not None else (os.cpu_count() or 1), minimum=1)
    # dashboard_address ":0": the scheduler's HTTP routes on a free port (8787 may be another cluster's)
    config = LOCAL_CLUSTER_CONFIG if cluster_config is None else dict(cluster_config)
    af = integer("allowed_failures", allowed_failures, minimum=0)
    with dask.config.set({**config, "distributed.scheduler.allowed-failures": af}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


# --------------------------------------------------------------------------- campaign
@dataclass(frozen=True)
class CampaignResult:
    """What `run_campaign` did.

    Attributes
    ----------
    out : Path
        The campaign directory (``records.sqlite``, ``summary.json``).
    summary : dict
        The final ``summary.json``.
    ran : int
        Cases run by this call (the others were in the store already).
    """

    out: Path
    summary: dict
    ran: int


def _failed_record(fn: Callable, case: Case, fut) -> Record:
    """The record of a case whose future erred (its worker died twice, or the result did not come back)."""
    try:
        exc = fut.exception()
        tb = "".join(traceback.format_exception(type(exc), exc, fut.traceback()))
    except Exception as err:  # the future's error itself could not be retrieved
        tb = f"{type(err).__name__}: {err}"
    return Record(case.case_id, fn_name(fn), case.params, case.seed, STATUS_FAILED, {}, None, None, "", "", tb)


def run_campaign(fn: Callable, cases: Sequence[Case], out: str | Path, *, workers: int | None = None,
                 scheduler: str | None = None, resume: bool = False, tally=None, progress: bool = False,
                 connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S, summary_interval_s: float = 0.5,
                 extra_summary: dict | None = None, preload: tuple[str, ...] = (),
                 worker_plugins: Sequence[WorkerPlugin] = (),
                 on_record: Callable[[Record], None] | None = None,
                 cluster_config: dict | None = None, chunking: bool = True,
                 target_task_s: float = DEFAULT_TARGET_TASK_S, max_chunk: int = DEFAULT_MAX_CHUNK) -> CampaignResult:
    """Run ``fn`` on every case on dask and store one record per case in ``out/records.sqlite``.

    Parameters
    ----------
    fn : callable
        The case function (module docstring), importable on the workers.
    cases : sequence of Case
        Unique ``case_id``; the order is the submission order.
    out : path
        Campaign directory: ``records.sqlite`` and ``summary.json``.
    workers : int, optional
        Worker processes of the local cluster (default: the cores); ignored with ``scheduler``.
    scheduler : str, optional
        Address of a running dask scheduler.
    resume : bool
        Continue the campaign in ``out``: run only the cases without a record.  Without it, a
        store holding records is a `ConfigError` (nothing is overwritten).
    tally : object, optional
        Adds campaign-specific keys to the summary: ``tally.add(record)`` and ``tally.as_dict()``
        (e.g. `singletrack.analysis.campaign.summary.SuccessTally`).
    progress : bool
        A rich progress bar with the ETA on the terminal.
    connect_timeout_s : float
        Wait for ``scheduler`` at most this long.
    summary_interval_s : float
        ``summary.json`` is rewritten (atomically) at most this often while cases finish, and at the end.
    extra_summary : dict, optional
        Constant keys added to the summary (e.g. the campaign's settings).
    preload : tuple of str
        Modules every worker imports when it starts (a worker plugin), before any case is timed.
    worker_plugins : sequence of distributed.WorkerPlugin
        Registered on every worker (and on workers that join later), e.g.
        `singletrack.analysis.campaign.solvers.SolverCachePlugin`: the per-worker solver cache.
    on_record : callable, optional
        Called with each committed record (on the driver).
    cluster_config : dict, optional
        dask settings of the local cluster (`connect`; default `LOCAL_CLUSTER_CONFIG`).
    chunking : bool
        Several cases per dask task, sized from the measured case times (module docstring,
        `singletrack.analysis.campaign.chunks`); False: one task per case (the engine before chunks).
    target_task_s : float
        With chunks: the work per task aimed at, s.
    max_chunk : int
        With chunks: at most this many cases per task (1: one case per task, still streamed).

    Returns
    -------
    CampaignResult
    """
    t_start = time.perf_counter()
    cases = list(cases)
    for c in cases:
        if not isinstance(c, Case):
            raise ConfigError(f"cases contain {type(c).__name__}; accepted: Case objects")
    ids = [c.case_id for c in cases]
    if len(set(ids)) != len(ids):
        seen, dup = set(), []
        for i in ids:
            (dup.append(i) if i in seen else seen.add(i))
        raise ConfigError(f"cases have duplicated case_id {sorted(set(dup))[:5]}; accepted: unique ids")
    if not callable(fn):
        raise ConfigError(f"fn = {fn!r}; accepted: a callable case function")
    out = Path(out)
    with RecordStore(out / STORE_NAME) as store:
        if store.count() and not resume:
            raise ConfigError(f"out = {str(out)!r} holds a campaign with {store.count()} records; accepted: "
                              "resume=True (--resume) to continue it, or a new directory")
        store.plan(cases, cases_fingerprint(cases), fn_name(fn))
        done = store.done_ids()
        todo = [c for c in cases if c.case_id not in done]
        old_records = store.records()
        if tally is not None:
            for r in old_records:
                tally.add(r)
        counts = {"done": sum(r.status == STATUS_DONE for r in old_records),
                  "failed": sum(r.status == STATUS_FAILED for r in old_records)}
        writer = SummaryWriter(out / "summary.json", summary_interval_s)

        def summary(workers_n, address) -> dict:
            s = {"cases_total": len(cases), "cases_done": counts["done"] + counts["failed"],
                 "cases_failed": counts["failed"], "case_ids_duplicated": store.duplicated_ids(),
                 "wall_time_s": time.perf_counter() - t_start, "workers": workers_n, "scheduler": address,
                 "resumed_from": len(old_records), "store": STORE_NAME,
                 "cases_wall_s": (t_last[0] - t_first[0]) if t_first and t_last[0] else None}
            if extra_summary:
                s.update(extra_summary)
            if tally is not None:
                s.update(tally.as_dict())
            return s

        ran = 0
        t_first: list[float] = []  # first submission of this run
        t_last = [0.0]  # latest committed record
        sizer = ChunkSizer(1, target_task_s, max_chunk) if chunking else None  # validated before connecting
        with connect(workers, scheduler, timeout_s=connect_timeout_s, cluster_config=cluster_config,
                     allowed_failures=0 if chunking else 1) as client:
            if preload:
                client.register_plugin(_Preload(tuple(preload)))
            for plugin in worker_plugins:
                client.register_plugin(plugin)
            n_threads = sum(client.nthreads().values()) or 1
            address = client.scheduler.address
            writer.write(summary(n_threads, address), force=True)
            token = uuid.uuid4().hex[:8]
            with _progress(progress, len(cases), len(cases) - len(todo)) as advance:

                def commit(record: Record) -> None:
                    nonlocal ran
                    if store.put(record):
                        t_last[0] = time.perf_counter()
                        counts["done" if record.status == STATUS_DONE else "failed"] += 1
                        ran += 1
                        if tally is not None:
                            tally.add(record)
                        if on_record is not None:
                            on_record(record)
                    advance(record)
                    if writer.due():  # build the summary only to write it
                        writer.write(summary(n_threads, address))

                t_first.append(time.perf_counter())
                if chunking:
                    sizer.threads = n_threads
                    driver = ChunkDriver(client, fn, todo, commit, sizer,
                                         DEFAULT_CHUNK_WINDOW_PER_THREAD * n_threads, token)
                    driver.run()
                    if scheduler:
                        driver.clear_topic()
                    tasks = {"chunking": True, "target_task_s": sizer.target_task_s, "tasks": len(sizer.sizes),
                             "chunk_sizes": sizer.histogram(), "retries": driver.retries,
                             "late_records": driver.late_records}
                else:
                    _drive_tasks(client, fn, todo, commit, DEFAULT_WINDOW_PER_THREAD * n_threads, token)
                    tasks = {"chunking": False, "tasks": len(todo)}
            final = {**summary(n_threads, address), "tasks": tasks}
            writer.write(final, force=True)
    return CampaignResult(out, final, ran)


def _drive_tasks(client, fn: Callable, todo: Sequence[Case], commit: Callable[[Record], None], window: int,
                 token: str) -> None:
    """One dask task per case, whose result is its record (``chunking=False``); dask retries a dead worker's case."""
    from distributed import as_completed

    queue = iter(todo)
    by_key: dict[str, Case] = {}
    serial = itertools.count()
    ac = as_completed()

    def submit_next() -> None:
        case = next(queue, None)
        if case is not None:
            fut = client.submit(execute, fn, case, key=f"case-{token}-{next(serial)}", pure=False)
            by_key[fut.key] = case
            ac.add(fut)

    for _ in range(window):
        submit_next()
    for fut in ac:
        case = by_key.pop(fut.key)
        if fut.status == "finished":
            try:
                record = fut.result()
            except Exception:  # the result could not be brought back: a failed case
                record = _failed_record(fn, case, fut)
        else:
            record = _failed_record(fn, case, fut)
        fut.release()
        commit(record)
        submit_next()


@contextlib.contextmanager
def _progress(enabled: bool, total: int, completed: int):
    """A rich progress bar (count, elapsed, ETA); yields ``advance(record)``."""
    if not enabled:
        yield lambda record: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    failed = [0]
    with Progress(TextColumn("campaign"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[failed]}"),
                  TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn()) as bar:
        task = bar.add_task("cases", total=total, completed=completed, failed="")

        def advance(record: Record) -> None:
            if record.status == STATUS_FAILED:
                failed[0] += 1
            bar.update(task, advance=1, failed=f"{failed[0]} failed" if failed[0] else "")

        yield advance
