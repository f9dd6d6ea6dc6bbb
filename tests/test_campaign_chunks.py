"""Chunked campaigns (issue 17): several cases per dask task, each record streamed and committed as its case
ends; a case that raises or kills its worker mid-chunk; the chunk sizes; the store's ``attempts`` column."""

import os
import sqlite3
import sys
import time
from pathlib import Path

import cloudpickle
import msgpack
import pytest

from singletrack.analysis.campaign import Case, RecordStore, load_records, probe_case, run_campaign
from singletrack.analysis.campaign.cases import probe_value
from singletrack.analysis.campaign.chunks import ChunkDriver, ChunkSizer, record_from_message, record_message
from singletrack.analysis.campaign.engine import execute
from singletrack.errors import ConfigError

# the case function below runs on the workers: ship it by value (the tests directory is not importable there)
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def logging_case(params: dict, seed: int) -> dict:
    """Append the case id to ``params['log']`` (one line per run), then: work, raise, or kill the worker.

    ``die``: ``os._exit`` after ``work_s`` on every run; ``die_once``: only on the first run.  The
    death comes after the work (0.3 s): a crash mid-case, not at the instant the previous case ends.
    """
    with open(params["log"], "a") as fh:
        fh.write(params["id"] + "\n")
    time.sleep(params.get("work_s", 0.0))
    if params.get("die"):
        os._exit(3)
    if params.get("die_once"):
        runs = Path(params["log"]).read_text().split().count(params["id"])
        if runs == 1:
            os._exit(3)
    if params.get("fail"):
        raise RuntimeError(f"asked to fail ({params['id']})")
    return {"value": probe_value({"x": params.get("x", 0.0)}, seed)}


class FixedSizer(ChunkSizer):
    """Chunks of ``size`` cases whatever the measured times (a deterministic chunking for the tests)."""

    def __init__(self, size: int):
        super().__init__(2, max_chunk=size)
        self.size = size

    def next_size(self, remaining: int) -> int:
        n = min(self.size, remaining)
        self.sizes.append(n)
        return n


# --------------------------------------------------------------------------- the sizer
def test_sizer_aims_at_the_target_and_shrinks_at_the_end():
    s = ChunkSizer(2, target_task_s=0.5, max_chunk=32)
    assert s.next_size(100) == 1  # nothing measured yet: one case
    for t in (0.14, 0.13, 0.15):
        s.observe(t)
    assert s.case_time_s() == 0.14
    assert s.next_size(100) == 4  # ceil(0.5 / 0.14): a task of >= 0.5 s
    assert s.next_size(10) == 3  # guided: ceil(10 / (2 tail x 2 threads)), so the workers end together
    assert s.next_size(3) == 1 and s.next_size(1) == 1
    s.observe(None)  # an unmeasured case (a worker died) is ignored
    for _ in range(64):
        s.observe(0.001)  # fast cases: bounded by max_chunk
    assert s.next_size(10_000) == 32
    assert s.histogram() == {"1": 3, "3": 1, "4": 1, "32": 1}
    off = ChunkSizer(2, max_chunk=1)
    off.observe(0.001)
    assert off.next_size(100) == 1


@pytest.mark.parametrize("kw", [{"target_task_s": 0.0}, {"target_task_s": -1.0}, {"max_chunk": 0},
                                {"tail": 0.0}, {"threads": 0}])
def test_sizer_rejects_bad_settings(kw):
    args = {"threads": 2, **kw}
    with pytest.raises(ConfigError, match=next(iter(kw))):
        ChunkSizer(**args)


def test_run_campaign_rejects_bad_chunk_settings_before_running(tmp_path):
    with pytest.raises(ConfigError, match="target_task_s"):
        run_campaign(probe_case, [Case("a")], tmp_path / "x", target_task_s=0.0)
    assert not (tmp_path / "x" / "summary.json").exists()


def test_record_survives_the_event_encoding():
    rec = execute(probe_case, Case("a", {"x": 2.0, "tags": [1, 2]}, 3))
    rec = rec.__class__(**{**record_message(rec), "artifacts": {"blob": b"\x00\x01"}})
    # the scheduler relays events as msgpack (bytes kept as bytes)
    wire = msgpack.unpackb(msgpack.packb(record_message(rec), use_bin_type=True), raw=False)
    assert record_from_message(wire) == rec


def test_store_adds_the_attempts_column_to_an_older_store(tmp_path):
    path = tmp_path / "records.sqlite"
    with sqlite3.connect(path) as db:  # the records table as the previous version wrote it
        db.execute("CREATE TABLE records (case_id TEXT PRIMARY KEY, seq INTEGER NOT NULL, fn TEXT NOT NULL, "
                   "params TEXT NOT NULL, seed INTEGER NOT NULL, status TEXT NOT NULL, metrics TEXT NOT NULL, "
                   "wall_time_s REAL, cpu_time_s REAL, worker TEXT, version TEXT, traceback TEXT, "
                   "finished_at REAL NOT NULL)")
        db.execute("INSERT INTO records VALUES ('old', 1, 'm:f', '{}', 0, 'done', '{}', 0.1, 0.1, 'w', '0', '', 1.0)")
    with RecordStore(path) as store:
        assert [r.attempts for r in store.records()] == [1]
        rec = execute(probe_case, Case("new", {}, 1))
        assert store.put(rec.__class__(**{**record_message(rec), "attempts": 2}))
    df = load_records(tmp_path).set_index("case_id")
    assert df.loc["old", "attempts"] == 1 and df.loc["new", "attempts"] == 2


# --------------------------------------------------------------------------- on a cluster
@pytest.fixture(scope="module")
def cluster():
    import dask
    from distributed import LocalCluster

    # the engine's local rule with chunks: dask does not retry a lost task, the engine does
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    yield c
    c.close()


def test_chunks_commit_each_case_once_through_raises_and_worker_deaths(cluster, tmp_path):
    from distributed import Client

    log = tmp_path / "runs.log"

    def case(i, **kw):
        return Case(f"c{i:02d}", {"id": f"c{i:02d}", "log": str(log), "x": i / 10, "work_s": 0.02, **kw}, i)

    # chunks of 5: c00-c04, c05-c09, ...; the raise, the deaths and their chunk-mates sit mid-chunk
    special = {6: {"fail": True}, 12: {"die_once": True, "work_s": 0.3}, 17: {"die": True, "work_s": 0.3}}
    cases = [case(i, **special.get(i, {})) for i in range(25)]
    committed = []
    with Client(cluster) as client:
        client.wait_for_workers(2, timeout=120)  # a worker killed by an earlier test is back (else fail, not hang)
        driver = ChunkDriver(client, logging_case, cases, committed.append, FixedSizer(5), window=4, token="t1")
        driver.run()
    by_id = {r.case_id: r for r in committed}
    # every case has exactly one record, and each record came once
    assert sorted(by_id) == sorted(c.case_id for c in cases) and len(committed) == len(cases)
    runs = log.read_text().split()
    # a case that raised: failed with its traceback, and the rest of its chunk ran
    assert by_id["c06"].status == "failed" and "RuntimeError: asked to fail (c06)" in by_id["c06"].traceback
    assert all(by_id[f"c{i:02d}"].status == "done" for i in (5, 7, 8, 9))
    # the worker died under c12 once: c12 ran again and succeeded; under c17 twice: failed with KilledWorker
    assert by_id["c12"].status == "done" and by_id["c12"].attempts == 2 and runs.count("c12") == 2
    assert by_id["c17"].status == "failed" and "KilledWorker" in by_id["c17"].traceback
    assert by_id["c17"].attempts == 2 and runs.count("c17") == 2
    assert driver.retries == 2
    # their chunk-mates that had finished before a death were not run again; the later ones ran once
    for i in range(25):
        if i not in (12, 17):
            assert runs.count(f"c{i:02d}") == 1, f"c{i:02d} ran {runs.count(f'c{i:02d}')} times"
            assert by_id[f"c{i:02d}"].attempts == 1
    for i in range(25):
        if i not in special:
            assert by_id[f"c{i:02d}"].metrics["value"] == probe_value({"x": i / 10}, i)
    assert driver.late_records == 0


def test_campaign_sizes_chunks_from_the_case_times(cluster, tmp_path):
    cases = [Case(f"p{i:03d}", {"x": i / 10, "work_s": 0.01}, i) for i in range(120)]
    seen = []
    r = run_campaign(probe_case, cases, tmp_path / "c", scheduler=cluster.scheduler_address,
                     on_record=lambda rec: seen.append(rec.case_id))
    tasks = r.summary["tasks"]
    assert tasks["chunking"] is True and tasks["target_task_s"] == 0.5
    sizes = {int(k): v for k, v in tasks["chunk_sizes"].items()}
    assert sum(k * v for k, v in sizes.items()) == 120  # every case in one task, once
    assert max(sizes) > 5 and tasks["tasks"] < 60  # 10 ms cases: tasks of many cases
    assert len(seen) == 120 and len(set(seen)) == 120  # a record (and a progress step) per case
    df = load_records(tmp_path / "c")
    assert df["case_id"].is_unique and len(df) == 120 and (df["attempts"] == 1).all()
    # the unchunked engine is still there: one task per case
    r = run_campaign(probe_case, cases[:10], tmp_path / "d", scheduler=cluster.scheduler_address, chunking=False)
    assert r.summary["tasks"] == {"chunking": False, "tasks": 10} and r.summary["cases_done"] == 10
