"""Chunked execution of a campaign: several short cases per dask task, each record streamed as its case ends.

Why chunks
----------
A dask task costs the driver (client and, on a local cluster, the scheduler, which runs in the
driver's process) a submission, the scheduler's transitions, a result fetch from the worker and a
release, and it costs its worker a message round trip before the next task starts.  At ~0.14 s per
case that is ~20 tasks/s, and the driver took 9-13 % of a core the two workers needed (issue 17,
measured idle).  A chunk of ``k`` cases pays it once.  `ChunkSizer` picks ``k`` from the case
times measured so far, so that a task lasts about ``target_task_s`` (0.5 s by default); long cases
(a compare run, a DOA chunk) stay one per task.

What a chunk keeps
------------------
* **A record per case, committed as its case ends.**  `run_chunk` runs the cases one after another
  on its worker and sends each record, the moment it exists, to the driver as a dask event
  (``Worker.log_event`` on a topic of this run, relayed by the scheduler to the client's
  subscription; the client handles the scheduler's messages in order, so every record of a chunk
  reaches the driver before the chunk's own completion).  The driver commits each record in its
  own transaction, as before: a SIGKILL of the driver loses no committed record and leaves no half
  record; a resume runs exactly the cases without one.  The task returns only the ids it ran; an
  id whose record did not arrive (never seen; a safety net) is run again, once.
* **A case that raises** becomes a ``"failed"`` record with its traceback (`execute`); the rest
  of its chunk runs.
* **A worker killed mid-chunk.**  The chunk's records sent before the death are committed; the
  chunk's future then errs with ``KilledWorker``.  The case that was running is the first case of
  the chunk without a record (the cases run in order): it is charged with the death and run again
  alone (a chunk of one, so a second death takes nobody with it); the chunk's later cases go back
  to the queue, uncharged.  A case charged twice is recorded failed with the ``KilledWorker``
  traceback.  dask fails every task it had sent to the dead worker, the ones still queued there
  too: a chunk whose start event never arrived goes back to the queue uncharged.  The start
  event is written to the scheduler's socket before the chunk's first case runs
  (`_send_and_flush`, ~2 ms per chunk), so a case that kills its worker at once should still be
  charged; should the event be lost anyway, `MAX_UNEXPLAINED` such losses charge the chunk's first
  case, so nothing loops forever.  Known flaw, not understood yet: in about 1 of 10 runs of a test
  with a case that kills its worker at its first instant (twice), a case queued behind it that
  never ran was recorded failed (``attempts = 2``); that test is not in the suite.  ``Record.attempts``
  counts the runs (2 after one death).  On a local cluster the engine sets ``allowed-failures``
  to 0, so dask does not re-run the chunk itself and the engine's count is exact (but for a death
  within the ~2 ms a worker takes to send a record: the case before is then charged, and run
  again).  An external scheduler with ``allowed-failures = a > 0`` re-runs a lost task
  ``a`` times first (a chunk is then re-run from its start, and its records already committed are
  dropped on arrival), so a one-case task's ``KilledWorker`` is charged ``a + 1`` deaths.

The events a chunk sends stay in the scheduler's log of the topic (``distributed.admin.low-level-log-length``
of them, 1000 by default; the engine's local cluster keeps 16); the engine clears its topic at
the end of a run on an external scheduler.
"""

from __future__ import annotations

import dataclasses
import math
import queue
import statistics
import time
import traceback
from collections import Counter, deque
from collections.abc import Callable, Sequence

from singletrack._validate import integer, positive
from singletrack.analysis.campaign.spec import Case
from singletrack.analysis.campaign.store import STATUS_FAILED, Record

__all__ = ["ChunkSizer", "run_chunk", "record_message", "record_from_message", "ChunkDriver",
           "DEFAULT_TARGET_TASK_S", "DEFAULT_MAX_CHUNK"]

#: Seconds of work per dask task the sizer aims at.
DEFAULT_TARGET_TASK_S = 0.5
#: At most this many cases per task (bounds the work a driver kill can cost: window x chunk).
DEFAULT_MAX_CHUNK = 32
#: Deaths of its worker after which a case is recorded failed (1 run + 1 retry).
MAX_DEATHS = 2
#: Losses of a chunk that never said it started (queued on a dying worker, or killed within
#: milliseconds of starting, before its start event left) after which its first case is charged a death.
MAX_UNEXPLAINED = 3

_FIELDS = tuple(f.name for f in dataclasses.fields(Record))


def record_message(record: Record) -> dict:
    """``record`` as a msgpack-able dict (the payload of a record event)."""
    return {name: getattr(record, name) for name in _FIELDS}


def record_from_message(msg: dict) -> Record:
    """The `Record` of a record event (msgpack turns tuples into lists; the fields are JSON values or bytes)."""
    return Record(**{name: msg[name] for name in _FIELDS if name in msg})


def run_chunk(fn: Callable, cases: Sequence[Case], topic: str, tag: str = "") -> list[str]:
    """Run ``cases`` in order on this worker; send each record to ``topic`` as it is made; return the ids run.

    The first event, ``{"chunk": tag, "start": True}``, says the chunk started (a task only queued on
    a worker that dies is not charged with the death); then one ``{"chunk": tag, "record": ...}``
    per case.  Never raises for a case (`execute`).  Outside a dask worker nothing is sent.
    """
    from singletrack.analysis.campaign.engine import execute

    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):  # not inside a worker
        worker = None
    if worker is not None:
        _send_and_flush(worker, topic, {"chunk": tag, "start": True})
    ran = []
    for case in cases:
        record = execute(fn, case)
        if worker is not None:
            try:
                worker.log_event(topic, {"chunk": tag, "record": record_message(record)})
            except TypeError:  # not msgpack-able (a case function's odd artifact): record that instead
                bad = Record(case.case_id, record.fn, case.params, case.seed, STATUS_FAILED, {}, record.wall_time_s,
                             record.cpu_time_s, record.worker, record.version,
                             record.traceback + traceback.format_exc())
                worker.log_event(topic, {"chunk": tag, "record": record_message(bad)})
        ran.append(case.case_id)
    return ran


def _send_and_flush(worker, topic: str, msg: dict, timeout_s: float = 1.0) -> None:
    """``worker.log_event(topic, msg)`` and wait (at most ``timeout_s``) until it is written to the scheduler's socket.

    Once in the kernel's socket buffer the event reaches the scheduler even if the process dies
    the next instant, so a chunk whose first case kills its worker at once is still known to have
    started.  Costs one batched-send interval (2 ms), once per chunk.  Without the (internal)
    ``batched_stream`` counters, it only sends.
    """
    import threading

    stream = getattr(worker, "batched_stream", None)
    if stream is None or not hasattr(stream, "batch_count"):
        worker.log_event(topic, msg)
        return
    queued = threading.Event()
    batch = []

    def send() -> None:  # on the worker's event loop: the message joins the batch after the current one
        n = stream.message_count
        worker.batched_send({"op": "log-event", "topic": topic, "msg": msg})  # as Worker.log_event sends it
        batch.append(stream.batch_count + 1 if stream.message_count > n else -1)  # -1: not connected, dropped
        queued.set()

    worker.loop.add_callback(send)
    t_end = time.monotonic() + timeout_s
    if not queued.wait(timeout_s):
        return
    while stream.batch_count < batch[0] and time.monotonic() < t_end:
        time.sleep(0.0005)
    written = threading.Event()  # the loop runs this after the batch's write has handed its bytes to the socket
    worker.loop.add_callback(written.set)
    written.wait(max(0.0, t_end - time.monotonic()))


class ChunkSizer:
    """How many cases the next task gets: about ``target_task_s`` of work, fewer near the end.

    ``size = min(ceil(target_task_s / t), ceil(remaining / (tail * threads)), max_chunk)`` with ``t``
    the median of the last 64 measured case wall times; 1 before any case was measured.  The
    second term (guided self-scheduling) shrinks the chunks as the queue empties, so the workers
    finish within about one short chunk of each other.

    Parameters
    ----------
    threads : int
        Worker threads of the cluster.
    target_task_s : float
        Work per task aimed at, s (> 0).
    max_chunk : int
        Upper bound of the size (>= 1); 1 turns chunking off.
    tail : float
        Chunks in the queue's remainder per thread at least (> 0).
    """

    def __init__(self, threads: int, target_task_s: float = DEFAULT_TARGET_TASK_S,
                 max_chunk: int = DEFAULT_MAX_CHUNK, tail: float = 2.0):
        self.threads = integer("threads", threads, minimum=1)
        self.target_task_s = positive("target_task_s", target_task_s, unit="s")
        self.max_chunk = integer("max_chunk", max_chunk, minimum=1)
        self.tail = positive("tail", tail)
        self._times: deque[float] = deque(maxlen=64)
        #: sizes handed out, in order
        self.sizes: list[int] = []

    def observe(self, wall_time_s: float | None) -> None:
        """Add a measured case wall time, s (None: not measured, ignored)."""
        if wall_time_s is not None and math.isfinite(wall_time_s) and wall_time_s >= 0:
            self._times.append(float(wall_time_s))

    def case_time_s(self) -> float | None:
        """The current estimate of one case's wall time, s (None before any measurement)."""
        return statistics.median(self._times) if self._times else None

    def next_size(self, remaining: int) -> int:
        """The size of the next chunk, given ``remaining`` cases not yet submitted (>= 1)."""
        t = self.case_time_s()
        if t is None or self.max_chunk == 1:
            size = 1
        else:
            by_time = math.ceil(self.target_task_s / max(t, 1e-6))
            by_tail = math.ceil(remaining / (self.tail * self.threads))
            size = max(1, min(by_time, by_tail, self.max_chunk))
        size = max(1, min(size, remaining))
        self.sizes.append(size)
        return size

    def histogram(self) -> dict[str, int]:
        """``{size: tasks}`` of the sizes handed out (keys as str, for JSON)."""
        return {str(k): v for k, v in sorted(Counter(self.sizes).items())}


def _is_worker_loss(exc: BaseException) -> bool:
    from distributed.scheduler import KilledWorker

    return isinstance(exc, KilledWorker)


def _scheduler_allowed_failures(dask_scheduler=None) -> int:
    return int(getattr(dask_scheduler, "allowed_failures", 0))


def _truncate_topic(topic: str, dask_scheduler=None) -> None:
    broker = getattr(dask_scheduler, "_broker", None)
    if broker is not None:
        broker.truncate(topic)


class ChunkDriver:
    """The driver's side of a chunked campaign (module docstring): submit chunks, commit records as they stream in.

    Parameters
    ----------
    client : distributed.Client
    fn : callable
        The case function.
    todo : sequence of Case
        The cases to run, in submission order.
    commit : callable
        ``commit(record) -> None``: store the record (one transaction) and count it; called once per
        case, on this thread.
    sizer : ChunkSizer
    window : int
        Tasks in flight at most.
    token : str
        Unique per run (task keys, the event topic).
    """

    def __init__(self, client, fn: Callable, todo: Sequence[Case], commit: Callable[[Record], None],
                 sizer: ChunkSizer, window: int, token: str):
        self.client, self.fn, self.commit, self.sizer = client, fn, commit, sizer
        self.window = integer("window", window, minimum=1)
        self.topic = f"singletrack-campaign-{token}"
        self.token = token
        self._pending: deque[Case] = deque(todo)
        self._alone: deque[Case] = deque()  # cases charged with a death: rerun one per task
        self._wanted = {c.case_id: c for c in todo}
        self._committed: set[str] = set()
        self._deaths: Counter = Counter()
        self._rerun_lost: Counter = Counter()
        self._unexplained: Counter = Counter()
        self._started: set[str] = set()  # chunk keys whose start event arrived
        self._inflight: dict[str, list[Case]] = {}
        self._inbox: queue.Queue = queue.Queue()
        self._serial = 0
        try:
            self._allowed_failures = int(client.run_on_scheduler(_scheduler_allowed_failures))
        except Exception:  # a scheduler that refuses to run functions: assume dask's count is not ours
            self._allowed_failures = 0
        #: engine retries made (a case rerun after its worker died)
        self.retries = 0
        #: records that arrived for a case already committed (a chunk re-run by dask itself), dropped
        self.late_records = 0

    # ------------------------------------------------------------------ events (client's loop thread)
    def _on_event(self, event) -> None:
        self._inbox.put(("event", event[1]))

    def _on_done(self, fut) -> None:
        self._inbox.put(("task", fut))

    # ------------------------------------------------------------------ submission
    def _submit(self, chunk: list[Case]) -> None:
        self._serial += 1
        key = f"chunk-{self.token}-{self._serial}"
        fut = self.client.submit(run_chunk, self.fn, chunk, self.topic, key, key=key, pure=False)
        self._inflight[fut.key] = chunk
        fut.add_done_callback(self._on_done)

    def _fill(self) -> None:
        while len(self._inflight) < self.window and (self._alone or self._pending):
            if self._alone:
                self._submit([self._alone.popleft()])
                continue
            n = self.sizer.next_size(len(self._pending))
            self._submit([self._pending.popleft() for _ in range(n)])

    # ------------------------------------------------------------------ the loop
    def run(self) -> None:
        """Run every case; return when each has a committed record."""
        self.client.subscribe_topic(self.topic, self._on_event)
        try:
            self._fill()
            while self._inflight:
                try:
                    kind, item = self._inbox.get(timeout=1.0)
                except queue.Empty:
                    continue
                if kind == "event":
                    self._started.add(item["chunk"])
                    if "record" in item:
                        self._record(record_from_message(item["record"]))
                else:
                    self._task_done(item)
                self._fill()
        finally:
            try:
                self.client.unsubscribe_topic(self.topic)
            except Exception:  # the client is closing
                pass

    def clear_topic(self) -> None:
        """Drop this run's events from the scheduler's log (an external scheduler outlives the run)."""
        try:
            self.client.run_on_scheduler(_truncate_topic, self.topic)
        except Exception:  # a scheduler that refuses to run functions keeps at most its log length
            pass

    def _record(self, record: Record, attempts: int | None = None) -> None:
        cid = record.case_id
        if cid in self._committed or cid not in self._wanted:
            self.late_records += 1
            return
        self._committed.add(cid)
        self.sizer.observe(record.wall_time_s)
        runs = 1 + self._deaths[cid] if attempts is None else attempts
        self.commit(dataclasses.replace(record, attempts=runs))

    def _task_done(self, fut) -> None:
        chunk = self._inflight.pop(fut.key)
        started = fut.key in self._started
        self._started.discard(fut.key)
        unfinished = [c for c in chunk if c.case_id not in self._committed]
        if fut.status == "finished":
            fut.release()
            for c in unfinished:  # ran, but its record never arrived: run it again, once
                self._rerun_lost[c.case_id] += 1
                if self._rerun_lost[c.case_id] > 1:
                    self._fail(c, "the case ran twice but its record never reached the driver", attempts=2)
                else:
                    self._alone.append(c)
            return
        try:
            exc = fut.exception()
            tb = "".join(traceback.format_exception(type(exc), exc, fut.traceback()))
        except Exception as err:  # the future's error itself could not be retrieved
            exc, tb = err, f"{type(err).__name__}: {err}"
        fut.release()
        if not unfinished:
            return
        if not _is_worker_loss(exc):  # the task itself failed (e.g. fn not importable): every case left fails
            for c in unfinished:
                self._fail(c, tb)
            return
        suspect, rest = unfinished[0], unfinished[1:]
        if not started:  # dask fails every task sent to the dead worker, queued ones too: not charged
            self._unexplained[suspect.case_id] += 1
            if self._unexplained[suspect.case_id] < MAX_UNEXPLAINED:
                again = [c for c in unfinished if not self._deaths[c.case_id]]
                self._alone.extend(c for c in unfinished if self._deaths[c.case_id])  # a charged case stays alone
                self._pending.extendleft(reversed(again))
                return
            self._unexplained[suspect.case_id] = 0
        self._deaths[suspect.case_id] += (1 + self._allowed_failures) if len(chunk) == 1 else 1
        if self._deaths[suspect.case_id] >= MAX_DEATHS:
            self._fail(suspect, tb)
        else:
            self.retries += 1
            self._alone.append(suspect)
        self._pending.extendleft(reversed(rest))

    def _fail(self, case: Case, tb: str, attempts: int | None = None) -> None:
        from singletrack.analysis.campaign.engine import fn_name

        self._record(Record(case.case_id, fn_name(self.fn), case.params, case.seed, STATUS_FAILED, {}, None, None,
                            "", "", tb), attempts=attempts or max(1, self._deaths[case.case_id]))
