"""The campaign engine on real dask clusters (issue 17): SIGKILL and resume, worker deaths, bad schedulers,
a scheduler and workers started with the dask CLI, and a robustness campaign through the CLI."""

import json
import os
import random
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from singletrack.analysis.campaign import (
    Case,
    RecordStore,
    binomial_ci95,
    load_dataset_bytes,
    load_records,
    probe_case,
    run_campaign,
)
from singletrack.analysis.campaign.cases import probe_value
from singletrack.cli import main
from singletrack.errors import ConfigError

#: Cases of the kill test: 150 probes of 30 ms each (sleep), about 2.3 s of work on 2 workers; each kill
#: comes at a random moment within half the fastest time the cases still left can take.
N_KILL = 150
KILL_WORK_S = 0.03


def kill_cases():
    return [Case(f"k{i:03d}", {"x": i / 10, "work_s": KILL_WORK_S}, i) for i in range(N_KILL)]


DRIVER = textwrap.dedent(f"""
    import sys
    from singletrack.analysis.campaign import Case, probe_case, run_campaign

    def cases():
        return [Case(f"k{{i:03d}}", {{"x": i / 10, "work_s": {KILL_WORK_S}}}, i) for i in range({N_KILL})]

    if __name__ == "__main__":
        run_campaign(probe_case, cases(), sys.argv[1], workers=2, resume=sys.argv[2] == "1")
""")


def _count(store: Path) -> int:
    if not store.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=5) as db:
            return int(db.execute("SELECT COUNT(*) FROM records").fetchone()[0])
    except sqlite3.OperationalError:  # created but no table yet
        return 0


def _kill_mid_campaign(script: Path, out: Path, resume: bool, rng: random.Random, log: Path) -> int:
    """Start the driver, wait for a new record, SIGKILL it after a random delay; return the records then."""
    store = out / "records.sqlite"
    before = _count(store)
    with open(log, "ab") as fh:
        proc = subprocess.Popen([sys.executable, str(script), str(out), "1" if resume else "0"],
                                stdout=fh, stderr=fh)
    deadline = time.monotonic() + 180
    while _count(store) <= before:
        if proc.poll() is not None:
            pytest.fail(f"driver exited ({proc.returncode}) before its first record: {log.read_text()[-2000:]}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("no record within 180 s")
        time.sleep(0.02)
    # The 2 workers finish at most 2 probes per KILL_WORK_S (each sleeps that long), so the cases left
    # cannot all complete within half their fastest possible time: the kill lands mid-campaign whatever
    # the machine's load (a fixed 1.5 s window let a resume with 70 cases left, 1.05 s, finish first).
    left = N_KILL - _count(store)
    time.sleep(rng.uniform(0.0, 0.5 * max(left - 2, 0) * KILL_WORK_S / 2))
    children = psutil.Process(proc.pid).children(recursive=True)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    # the cluster's processes (nannies, workers) notice their parent is gone and exit
    _, alive = psutil.wait_procs(children, timeout=30)
    for p in alive:
        p.kill()
    assert not alive, f"{len(alive)} worker processes outlived the killed driver"
    return _count(store)


def test_sigkill_at_random_moments_then_resume_loses_and_duplicates_nothing(tmp_path):
    seed = random.randrange(10**6)
    rng = random.Random(seed)
    script = tmp_path / "driver.py"
    script.write_text(DRIVER)
    out = tmp_path / "campaign"
    log = tmp_path / "driver.log"
    n1 = _kill_mid_campaign(script, out, False, rng, log)
    assert 0 < n1 < N_KILL, f"seed {seed}: kill 1 did not land mid-campaign ({n1} records)"
    n2 = _kill_mid_campaign(script, out, True, rng, log)  # killed again while resuming
    assert n1 < n2 < N_KILL, f"seed {seed}: kill 2 did not land mid-campaign ({n1} -> {n2} records)"
    result = run_campaign(probe_case, kill_cases(), out, workers=2, resume=True)
    assert result.ran == N_KILL - n2 and result.summary["resumed_from"] == n2
    df = load_records(out)
    expected = {c.case_id: probe_value(c.params, c.seed) for c in kill_cases()}
    assert len(df) == N_KILL, f"seed {seed}"                           # 0 lost ...
    assert df["case_id"].is_unique, f"seed {seed}"                    # ... 0 duplicated
    assert set(df["case_id"]) == set(expected)
    assert (df["status"] == "done").all()
    assert all(v == expected[c] for c, v in zip(df["case_id"], df["metrics.value"]))  # the same records
    s = json.loads((out / "summary.json").read_text())
    assert s["cases_total"] == s["cases_done"] == N_KILL and s["cases_failed"] == 0
    assert s["case_ids_duplicated"] == [] and s["workers"] == 2


def test_existing_store_needs_resume_and_the_same_plan(tmp_path):
    with RecordStore(tmp_path / "records.sqlite") as store:
        from singletrack.analysis.campaign import Record
        store.put(Record("a", "x:y", {}, 0, "done"))
    with pytest.raises(ConfigError, match="resume"):
        run_campaign(probe_case, [Case("a")], tmp_path)
    with RecordStore(tmp_path / "other.sqlite") as store:
        store.plan([Case("a")], "fp", "x:y")
    with pytest.raises(ConfigError):
        run_campaign(probe_case, [Case("a"), Case("a")], tmp_path / "fresh")  # duplicated ids


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_a_config_error_within_the_timeout(tmp_path):
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="did not answer"):
        run_campaign(probe_case, [Case("a")], tmp_path, scheduler=f"tcp://127.0.0.1:{_free_port()}",
                     connect_timeout_s=2.0)
    assert time.monotonic() - t0 < 2.0 + 10.0  # the timeout plus dask's connection set-up on a loaded machine


# --------------------------------------------------------------------------- a shared local cluster
@pytest.fixture(scope="module")
def cluster():
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):  # the engine's local rule
        c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    yield c
    c.close()


def test_failing_and_worker_killing_cases(cluster, tmp_path):
    # a case that raises is recorded as failed with its traceback; the others go on
    cases = [Case("ok0", {"x": 1.0}, 1), Case("raise", {"fail": True}, 2),
             Case("die-once", {"x": 2.0, "die_once": str(tmp_path / "marker")}, 3), Case("ok1", {"x": 3.0}, 4)]
    r = run_campaign(probe_case, cases, tmp_path / "a", scheduler=cluster.scheduler_address)
    df = load_records(tmp_path / "a").set_index("case_id")
    assert r.summary["cases_done"] == 4 and r.summary["cases_failed"] == 1
    assert df.loc["raise", "status"] == "failed" and "probe case asked to fail" in df.loc["raise", "traceback"]
    # the worker died on the first attempt: the case was retried once, on a fresh worker, and succeeded
    assert (tmp_path / "marker").exists()
    assert df.loc["die-once", "status"] == "done"
    assert df.loc["die-once", "metrics.value"] == probe_value({"x": 2.0}, 3)
    # a case that kills every worker it runs on: retried once, then failed with KilledWorker
    r = run_campaign(probe_case, [Case("die", {"die": True}, 0)], tmp_path / "b", scheduler=cluster.scheduler_address)
    rec = load_records(tmp_path / "b").iloc[0]
    assert rec["status"] == "failed" and "KilledWorker" in rec["traceback"]
    assert r.summary["cases_failed"] == 1


def test_robustness_cli_keeps_failed_trajectories(cluster, tmp_path):
    # A 20 ms wall budget stops every run early: each is a failure (mode wall_budget) whose
    # trajectory and record are stored and can be inspected.
    out = tmp_path / "rob"
    status = main(["campaign", "robustness", "--scenario", "eight-tracking", "--controllers", "eic",
                   "--samples", "2", "--seed", "3", "--t-final", "0.3", "--max-run-wall", "0.02",
                   "--scheduler", cluster.scheduler_address, "--no-progress", "--out", str(out)])
    assert status == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["cases_total"] == s["cases_done"] == 2
    assert s["success_rate"]["eic"] == {"successes": 0, "n": 2, "rate": 0.0, "ci95": binomial_ci95(0, 2)}
    assert s["failure_modes"]["eic"]["wall_budget"] == 2
    df = load_records(out)
    assert set(df["params.sample"]) == {0, 1} and (df["params.controller"] == "eic").all()
    with RecordStore(out / "records.sqlite") as store:
        ds = load_dataset_bytes(store.artifact("eic/0000", "trajectory.nc"))
    assert "phi_b" in ds and float(ds["time"].values[-1]) < 0.3
    # the interactive report: the failures' trajectories overlaid, every case in its table
    html = (out / "report.html").read_text()
    assert html.count('class="plotly-graph-div"') >= 2 and html.count("<tr data-status=") == 2


def test_perturbation_errors_stop_the_cli_before_anything_runs(tmp_path, capsys):
    status = main(["campaign", "robustness", "--samples", "2", "--t-final", "1", "--perturb", "m=uniform:-0.2,1.2",
                   "--out", str(tmp_path / "x")])
    assert status == 2 and "perturbation m" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------- the dask CLI
def test_campaign_against_dask_cli_scheduler_and_two_workers(tmp_path):
    dask_cli = Path(sys.executable).parent / "dask"
    if not dask_cli.exists():
        dask_cli = Path(shutil.which("dask") or "dask")
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1"}
    sched_file = tmp_path / "scheduler.json"
    logs = open(tmp_path / "dask.log", "wb")
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sched_file)], stdout=logs, stderr=logs, env=env)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            assert time.monotonic() < deadline, "dask scheduler did not start"
            time.sleep(0.1)
        for _ in range(2):
            procs.append(subprocess.Popen([str(dask_cli), "worker", "--scheduler-file", str(sched_file),
                                           "--nthreads", "1", "--nworkers", "1", "--no-dashboard"],
                                          stdout=logs, stderr=logs, env=env))
        address = json.loads(sched_file.read_text())["address"]
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=120)
            workers = set(client.scheduler_info()["workers"])
        # the engine's own campaign (probe cases: no numerics to import on the workers, so it stays short)
        cases = [Case(f"p{i:02d}", {"x": i / 4, "work_s": 0.05}, i) for i in range(20)]
        r = run_campaign(probe_case, cases, tmp_path / "c", scheduler=address, connect_timeout_s=30)
        assert r.summary["cases_done"] == r.summary["cases_total"] == 20 and r.summary["workers"] == 2
        assert r.summary["scheduler"] == address and r.summary["case_ids_duplicated"] == []
        df = load_records(tmp_path / "c")
        assert len(df) == 20 and df["case_id"].is_unique and (df["status"] == "done").all()
        assert all(v == probe_value(c.params, c.seed) for c, v in zip(cases, df.set_index("case_id").loc[
            [c.case_id for c in cases], "metrics.value"]))
        assert {w.split()[-1] for w in df["worker"]} <= workers  # every case ran on a dask-CLI worker
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        logs.close()


# --------------------------------------------------------------------------- the 1000-case goal
@pytest.mark.slow
def test_1000_case_robustness_campaign_survives_sigkill(tmp_path):
    """Issue 17 goal: 1000 short robustness runs (EIC and the velocity field on 500 plants, 0.1 s each)
    through the CLI, SIGKILLed at a random moment, resumed to the same 1000 records."""
    seed = random.randrange(10**6)
    rng = random.Random(seed)
    out = tmp_path / "rob"
    argv = [sys.executable, "-m", "singletrack", "campaign", "robustness", "--controllers", "eic,velocity-field",
            "--samples", "500", "--seed", "4", "--t-final", "0.1", "--workers", "2", "--no-progress",
            "--out", str(out)]
    store = out / "records.sqlite"
    log = open(tmp_path / "driver.log", "wb")
    proc = subprocess.Popen(argv, stdout=log, stderr=log)
    deadline = time.monotonic() + 600
    while _count(store) < 1:
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.1)
    time.sleep(rng.uniform(0.0, 60.0))
    children = psutil.Process(proc.pid).children(recursive=True)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    psutil.wait_procs(children, timeout=30)
    n_kill = _count(store)
    assert 0 < n_kill < 1000, f"seed {seed}: {n_kill} records at the kill"
    status = subprocess.run([*argv, "--resume"], stdout=log, stderr=log).returncode
    log.close()
    assert status == 0
    df = load_records(out)
    assert len(df) == 1000 and df["case_id"].is_unique, f"seed {seed}"
    s = json.loads((out / "summary.json").read_text())
    assert s["cases_done"] == 1000 and s["case_ids_duplicated"] == [] and s["resumed_from"] == n_kill
    assert sum(r["n"] for r in s["success_rate"].values()) == 1000
