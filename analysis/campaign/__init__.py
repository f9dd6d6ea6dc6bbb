"""Campaigns: many independent cases on dask.distributed, stored one record per case, resumable (issue 17).

A *case* is a pure function of its parameters (`Case`: id, params, seed) that returns a record:
parameters, seed, status, metrics, wall time, worker, package version, and the traceback of a
failure.  The engine (`run_campaign`) runs the cases on a `distributed.LocalCluster` (one
single-thread worker process per core) or on an existing scheduler (``scheduler="tcp://HOST:8786"``),
and commits each record to a SQLite store (`RecordStore`, why SQLite: `store`) the moment its case
returns, so a campaign killed at any moment resumes (``resume=True``) with nothing lost or recorded
twice.  `load_records` reads a store into pandas.

Modules: `spec` (cases, perturbation distributions), `store` (the SQLite store), `engine` (the
dask driver), `summary` (``summary.json``, success rates with exact binomial intervals), `cases`
(the case functions: a closed-loop run, a probe), `solvers` (the per-worker solver cache, a worker
plugin), `robustness` (the Monte Carlo robustness campaign), `sweep` (TOPP / OCP lap time against one
parameter), `doa` (DOA sampling in chunks of initial states, with its registry of systems).

Scaling out: start ``dask scheduler`` on one machine and ``dask worker tcp://HOST:8786
--nthreads 1 --nworkers N`` on each machine with singletrack installed, then pass
``--scheduler tcp://HOST:8786``.  Start the scheduler with
``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=0`` to get the local cluster's rule for a case
that kills its worker: the engine (`chunks`) counts the deaths itself and runs such a case once more,
alone, then records it as failed (with dask's own retries on top it could run up to 4 times).
"""

from singletrack.analysis.campaign.cases import closed_loop_case, compare_options, load_dataset_bytes, probe_case
from singletrack.analysis.campaign.engine import CampaignResult, CaseOutput, connect, execute, run_campaign
from singletrack.analysis.campaign.robustness import robustness_cases, run_robustness
from singletrack.analysis.campaign.solvers import SolverCache, SolverCachePlugin, worker_solvers
from singletrack.analysis.campaign.spec import (
    DEFAULT_PERTURBATIONS,
    PERTURBED,
    Case,
    Choice,
    Normal,
    PerturbationSpec,
    Uniform,
    cases_fingerprint,
    parse_distribution,
    parse_perturbations,
)
from singletrack.analysis.campaign.store import STORE_NAME, Record, RecordStore, load_records
from singletrack.analysis.campaign.summary import SuccessTally, binomial_ci95, failure_mode

__all__ = [
    "Case", "Uniform", "Normal", "Choice", "PerturbationSpec", "PERTURBED", "DEFAULT_PERTURBATIONS",
    "parse_distribution", "parse_perturbations", "cases_fingerprint",
    "Record", "RecordStore", "load_records", "STORE_NAME",
    "CaseOutput", "CampaignResult", "execute", "connect", "run_campaign",
    "SuccessTally", "binomial_ci95", "failure_mode",
    "closed_loop_case", "probe_case", "compare_options", "load_dataset_bytes",
    "robustness_cases", "run_robustness", "SolverCache", "SolverCachePlugin", "worker_solvers",
]
