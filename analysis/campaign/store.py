"""The results store of a campaign: one SQLite file, one row per case, each committed on its own.

Why SQLite (and not Parquet files plus a manifest, or Zarr)
-----------------------------------------------------------
* **Atomic per record, whatever kills the process.**  Each record is one transaction; SQLite's
  write-ahead log makes a commit all-or-nothing under SIGKILL (the next open rolls an unfinished
  one back) and, with ``synchronous=FULL``, durable once `RecordStore.put` returns.  Parquet
  needs a file per record plus a manifest that must itself be rewritten atomically (O(n) per
  record, O(n^2) per campaign) or reconciled with the directory on resume; Zarr appends are not
  atomic across its chunk and metadata files.
* **No duplicates by construction, and visible if attempted.**  ``case_id`` is the primary key.
  The engine never inserts a case it already has; if it ever tried, the insert fails, the store
  keeps the first record and the attempt is listed (`RecordStore.duplicates_attempted`, the
  ``case_ids_duplicated`` of ``summary.json``), so a resume bug shows instead of hiding.
* **Queried with pandas while it runs.**  `load_records` (or ``pandas.read_sql`` on the file)
  reads a consistent snapshot; WAL lets a reader run beside the writing campaign.
* **Nothing to install**: ``sqlite3`` is in the standard library; thousands of records are one
  file, not thousands.

Only the driver writes: workers return records to it (`singletrack.analysis.campaign.engine`),
so a store on the driver's disk works with workers on other machines.

Tables
------
``records``: ``case_id`` (primary key), ``seq`` (commit order), ``fn`` (the case function),
``params`` (JSON), ``seed``, ``status`` (``"done"``: the function returned; ``"failed"``: it
raised or its worker died twice), ``metrics`` (JSON), ``wall_time_s``, ``cpu_time_s``, ``worker``, ``version``
(of singletrack), ``traceback``, ``finished_at`` (Unix time), ``attempts`` (the runs the engine gave the
case: 2 after its worker died once under it; a store written before the column existed gets it, at 1).
``artifacts``: ``(case_id, name)`` -> bytes, e.g. the NetCDF trajectory of a failed closed loop,
written in the same transaction as its record.
``cases``: the planned cases (``case_id``, ``params``, ``seed``), written once when the campaign
starts; ``meta``: key/value text (the plan's fingerprint, the case function).
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from singletrack.errors import ConfigError

__all__ = ["Record", "RecordStore", "load_records", "STATUS_DONE", "STATUS_FAILED", "STORE_NAME"]

STATUS_DONE = "done"
STATUS_FAILED = "failed"
#: File name of the store inside a campaign's output directory.
STORE_NAME = "records.sqlite"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS records (
    case_id TEXT PRIMARY KEY,
    seq INTEGER NOT NULL,
    fn TEXT NOT NULL,
    params TEXT NOT NULL,
    seed INTEGER NOT NULL,
    status TEXT NOT NULL,
    metrics TEXT NOT NULL,
    wall_time_s REAL,
    cpu_time_s REAL,
    worker TEXT,
    version TEXT,
    traceback TEXT,
    finished_at REAL NOT NULL,
    attempts INTEGER NOT NULL DEFAULT 1
);
CREATE TABLE IF NOT EXISTS artifacts (
    case_id TEXT NOT NULL,
    name TEXT NOT NULL,
    data BLOB NOT NULL,
    PRIMARY KEY (case_id, name)
);
CREATE TABLE IF NOT EXISTS cases (
    case_id TEXT PRIMARY KEY,
    ord INTEGER NOT NULL,
    params TEXT NOT NULL,
    seed INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
"""


@dataclass(frozen=True)
class Record:
    """The outcome of one case.

    Attributes
    ----------
    case_id, fn : str
        The case and the qualified name of its function.
    params : dict
        The case's parameters.
    seed : int
    status : {"done", "failed"}
    metrics : dict
        What the function returned (JSON values); empty for a failed case.
    wall_time_s : float or None
        Time inside the case function on its worker, s.
    cpu_time_s : float or None
        CPU time of the worker process over the same span, s (on a shared machine the gap to
        ``wall_time_s`` is time the worker waited for a core).
    worker : str
        ``host:pid`` and the dask address of the worker that ran it.
    version : str
        singletrack's version on that worker.
    traceback : str
        The formatted exception of a failed case, else "".
    artifacts : dict of str -> bytes
        Stored in their own table, not loaded by `load_records`.
    finished_at : float
        Unix time the record was made.
    attempts : int
        How many times the engine ran the case: 1, or 2 when its first worker died under it (the
        engine's retry; a scheduler's own retries, ``allowed-failures`` > 0, are not seen).
    """

    case_id: str
    fn: str
    params: dict
    seed: int
    status: str
    metrics: dict = field(default_factory=dict)
    wall_time_s: float | None = None
    cpu_time_s: float | None = None
    worker: str = ""
    version: str = ""
    traceback: str = ""
    artifacts: dict = field(default_factory=dict)
    finished_at: float = field(default_factory=time.time)
    attempts: int = 1


class RecordStore:
    """A campaign's SQLite store (module docstring).  Open with a path; use as a context manager.

    Parameters
    ----------
    path : path
        The ``.sqlite`` file (created with its parent directory).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if self.path.is_dir():
            raise ConfigError(f"store path = {str(path)!r} is a directory; accepted: a file path")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # isolation_level=None: explicit BEGIN/COMMIT, one transaction per record.
        self._db = sqlite3.connect(self.path, isolation_level=None, timeout=30.0)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.executescript(_SCHEMA)
        columns = {r[1] for r in self._db.execute("PRAGMA table_info(records)")}
        if "attempts" not in columns:  # a store of an earlier version: one run per case
            self._db.execute("ALTER TABLE records ADD COLUMN attempts INTEGER NOT NULL DEFAULT 1")
        row = self._db.execute("SELECT COALESCE(MAX(seq), 0) FROM records").fetchone()
        self._seq = int(row[0])
        #: case ids whose insert found a record already there (should stay empty)
        self.duplicates_attempted: list[str] = []

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> RecordStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ the plan
    def plan(self, cases: Iterable, fingerprint: str, fn: str) -> None:
        """Record the planned cases once; a store planned before must hold the same plan (else ConfigError)."""
        old = self.meta("fingerprint")
        if old is not None:
            if old != fingerprint or self.meta("fn") != fn:
                raise ConfigError(f"store {str(self.path)!r} holds another campaign (fingerprint {old[:12]}, "
                                  f"fn {self.meta('fn')}); accepted: resume with the same cases and function, "
                                  "or a new --out directory")
            return
        with self._transaction():
            self._db.executemany("INSERT INTO cases (case_id, ord, params, seed) VALUES (?, ?, ?, ?)",
                                 ((c.case_id, i, json.dumps(c.params, sort_keys=True), c.seed)
                                  for i, c in enumerate(cases)))
            self._db.executemany("INSERT INTO meta (key, value) VALUES (?, ?)",
                                 (("fingerprint", fingerprint), ("fn", fn)))

    def meta(self, key: str) -> str | None:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else row[0]

    def set_meta(self, key: str, value: str) -> None:
        with self._transaction():
            self._db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, str(value)))

    def planned_ids(self) -> list[str]:
        return [r[0] for r in self._db.execute("SELECT case_id FROM cases ORDER BY ord")]

    # ------------------------------------------------------------------ records
    def done_ids(self) -> set[str]:
        """Identifiers of every recorded case (done or failed)."""
        return {r[0] for r in self._db.execute("SELECT case_id FROM records")}

    def count(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM records").fetchone()[0])

    def put(self, record: Record) -> bool:
        """Commit ``record`` and its artifacts in one transaction; False (and nothing written) if its id is there."""
        try:
            with self._transaction():
                self._db.execute(
                    "INSERT INTO records (case_id, seq, fn, params, seed, status, metrics, wall_time_s, cpu_time_s,"
                    " worker, version, traceback, finished_at, attempts)"
                    " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (record.case_id, self._seq + 1, record.fn, json.dumps(record.params, sort_keys=True),
                     int(record.seed), record.status, json.dumps(record.metrics, sort_keys=True),
                     record.wall_time_s, record.cpu_time_s, record.worker, record.version, record.traceback,
                     record.finished_at, int(record.attempts)))
                self._db.executemany("INSERT INTO artifacts (case_id, name, data) VALUES (?, ?, ?)",
                                     ((record.case_id, str(k), sqlite3.Binary(bytes(v)))
                                      for k, v in record.artifacts.items()))
        except sqlite3.IntegrityError:
            self.duplicates_attempted.append(record.case_id)
            return False
        self._seq += 1
        return True

    def records(self) -> list[Record]:
        """Every record in commit order (artifacts not loaded)."""
        rows = self._db.execute("SELECT case_id, fn, params, seed, status, metrics, wall_time_s, cpu_time_s, worker,"
                                " version, traceback, finished_at, attempts FROM records ORDER BY seq").fetchall()
        return [Record(r[0], r[1], json.loads(r[2]), r[3], r[4], json.loads(r[5]), r[6], r[7], r[8] or "",
                       r[9] or "", r[10] or "", {}, r[11], int(r[12])) for r in rows]

    def artifact(self, case_id: str, name: str) -> bytes | None:
        row = self._db.execute("SELECT data FROM artifacts WHERE case_id = ? AND name = ?",
                               (case_id, name)).fetchone()
        return None if row is None else bytes(row[0])

    def artifact_names(self, case_id: str) -> list[str]:
        return [r[0] for r in self._db.execute("SELECT name FROM artifacts WHERE case_id = ? ORDER BY name",
                                               (case_id,))]

    def duplicated_ids(self) -> list[str]:
        """Case ids stored more than once (the primary key forbids it) plus those whose insert was refused."""
        rows = self._db.execute("SELECT case_id FROM records GROUP BY case_id HAVING COUNT(*) > 1").fetchall()
        return sorted({r[0] for r in rows} | set(self.duplicates_attempted))

    # ------------------------------------------------------------------ helpers
    class _Tx:
        def __init__(self, db):
            self.db = db

        def __enter__(self):
            self.db.execute("BEGIN IMMEDIATE")

        def __exit__(self, exc_type, *_):
            self.db.execute("ROLLBACK" if exc_type else "COMMIT")

    def _transaction(self):
        return self._Tx(self._db)


def _flatten(prefix: str, d: Mapping) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flatten(f"{prefix}{k}.", v))
        else:
            out[f"{prefix}{k}"] = v
    return out


def load_records(path: str | Path):
    """The records of a store as a `pandas.DataFrame`, one row per case in commit order.

    Columns: ``case_id, fn, seed, status, wall_time_s, cpu_time_s, worker, version, traceback, finished_at,
    attempts``,
    then ``params.<name>`` and ``metrics.<name>`` (nested dicts flattened with dots).  ``path``
    is the ``.sqlite`` file or the campaign directory holding it.
    """
    import pandas as pd

    p = Path(path)
    if p.is_dir():
        p = p / STORE_NAME
    if not p.is_file():
        raise ConfigError(f"load_records: path = {str(path)!r} has no store; accepted: a campaign directory "
                          f"or its {STORE_NAME}")
    db = sqlite3.connect(f"file:{p}?mode=ro", uri=True)
    try:
        raw = pd.read_sql("SELECT * FROM records ORDER BY seq", db)
    finally:
        db.close()
    rows = []
    for _, r in raw.iterrows():
        row = {k: r[k] for k in ("case_id", "fn", "seed", "status", "wall_time_s", "cpu_time_s", "worker", "version",
                                 "traceback", "finished_at", "attempts")}
        row.update(_flatten("params.", json.loads(r["params"])))
        row.update(_flatten("metrics.", json.loads(r["metrics"])))
        rows.append(row)
    return pd.DataFrame(rows, columns=None if rows else list(raw.columns))
