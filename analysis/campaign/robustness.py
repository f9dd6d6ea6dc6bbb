"""Monte Carlo robustness: controllers x perturbed plants drawn from distributions, on the campaign engine.

Sample ``i`` (``0 <= i < samples``) is one perturbed world (`PerturbationSpec.sample` with the
campaign's seed): mass, CoG height and tire-stiffness factors, a measurement delay and a noise
factor, plus its noise seed.  Every controller runs on every sample (common random numbers), so
``samples x len(controllers)`` cases, with ids ``<controller>/<i>``.  ``summary.json`` carries,
per controller, the success rate with its exact binomial 95 % interval, the failure modes and the
position-error distribution (`SuccessTally`).
"""

from __future__ import annotations

import math
from pathlib import Path

from singletrack._validate import integer, nonnegative, positive
from singletrack.analysis.campaign.cases import closed_loop_case
from singletrack.analysis.campaign.engine import DEFAULT_CONNECT_TIMEOUT_S, CampaignResult, run_campaign
from singletrack.analysis.campaign.report import campaign_report
from singletrack.analysis.campaign.solvers import SolverCachePlugin
from singletrack.analysis.campaign.spec import DEFAULT_PERTURBATIONS, Case, PerturbationSpec
from singletrack.analysis.campaign.summary import SuccessTally
from singletrack.errors import ConfigError

__all__ = ["robustness_cases", "run_robustness"]


def robustness_cases(scenario: str, controllers, samples: int, seed: int, t_final: float, *,
                     perturbations: PerturbationSpec = DEFAULT_PERTURBATIONS, nmpc_horizon: int | None = None,
                     max_run_wall_s: float | None = None) -> list[Case]:
    """The cases of a robustness campaign (module docstring), validated before anything runs.

    Parameters
    ----------
    scenario : str
        A key of `singletrack.analysis.scenarios.SCENARIOS`.
    controllers : sequence of str
        Of `singletrack.analysis.compare.cases.KNOWN_CONTROLLERS` (the three compared controllers
        and ``nmpc-multistage``).
    samples : int
        Perturbed worlds, >= 1.
    seed : int
        Campaign seed, >= 0.
    t_final : float
        Simulated time of each run, s.
    perturbations : PerturbationSpec
    nmpc_horizon : int, optional
        NMPC horizon (default: the comparison's, 40).
    max_run_wall_s : float, optional
        Wall-clock budget of one run, s.

    Returns
    -------
    list of Case
        Ordered sample by sample (all controllers of sample 0 first), so a partial campaign
        holds paired runs.
    """
    from singletrack.analysis.compare.cases import KNOWN_CONTROLLERS
    from singletrack.analysis.scenarios import SCENARIOS

    if scenario not in SCENARIOS:
        raise ConfigError(f"scenario = {scenario!r}; accepted: {', '.join(SCENARIOS)}")
    controllers = tuple(controllers)
    if not controllers:
        raise ConfigError("controllers = (); accepted: one or more of " + ", ".join(KNOWN_CONTROLLERS))
    for c in controllers:
        if c not in KNOWN_CONTROLLERS:
            raise ConfigError(f"controller = {c!r}; accepted: {', '.join(KNOWN_CONTROLLERS)}")
    if len(set(controllers)) != len(controllers):
        raise ConfigError(f"controllers = {controllers}; accepted: each at most once")
    samples = integer("samples", samples, minimum=1)
    seed = integer("seed", seed, minimum=0)
    t_final = positive("t_final", t_final, unit="s")
    if not isinstance(perturbations, PerturbationSpec):
        raise ConfigError(f"perturbations of type {type(perturbations).__name__}; accepted: PerturbationSpec")
    if nmpc_horizon is not None:
        nmpc_horizon = integer("nmpc_horizon", nmpc_horizon, minimum=2)
    if max_run_wall_s is not None:
        max_run_wall_s = positive("max_run_wall_s", max_run_wall_s, unit="s")
    width = max(4, int(math.log10(samples)) + 1)
    cases = []
    for i in range(samples):
        draw = perturbations.sample(seed, i)
        noise_seed = draw.pop("noise_seed")
        for c in controllers:
            params = {"scenario": scenario, "controller": c, "t_final": t_final, "sample": i, **draw}
            if nmpc_horizon is not None:
                params["nmpc_horizon"] = nmpc_horizon
            if max_run_wall_s is not None:
                params["max_run_wall_s"] = max_run_wall_s
            cases.append(Case(f"{c}/{i:0{width}d}", params, noise_seed))
    return cases


def run_robustness(scenario: str, controllers, samples: int, seed: int, t_final: float, out: str | Path, *,
                   perturbations: PerturbationSpec = DEFAULT_PERTURBATIONS, workers: int | None = None,
                   scheduler: str | None = None, resume: bool = False, nmpc_horizon: int | None = None,
                   max_run_wall_s: float | None = None, progress: bool = False,
                   connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S) -> CampaignResult:
    """Plan (`robustness_cases`) and run a robustness campaign into ``out`` (`run_campaign`).

    ``out/summary.json`` holds the engine's keys and ``success_rate`` (per controller:
    ``successes``, ``n``, ``rate``, ``ci95``), ``failure_modes``, ``errors``, and the settings;
    ``out/report.html`` the interactive report (`singletrack.analysis.campaign.report`).
    """
    nonnegative("connect_timeout_s", connect_timeout_s, unit="s")
    cases = robustness_cases(scenario, controllers, samples, seed, t_final, perturbations=perturbations,
                             nmpc_horizon=nmpc_horizon, max_run_wall_s=max_run_wall_s)
    controllers = tuple(controllers)
    settings = {"campaign": "robustness", "scenario": scenario, "controllers": list(controllers),
                "samples": samples, "seed": seed, "t_final_s": t_final,
                "perturbations": perturbations.describe(), "nmpc_horizon": nmpc_horizon,
                "max_run_wall_s": max_run_wall_s,
                "success_rule": "no fall (|phi_b| < 60 deg), no wheel lift, no exception, max position error < 5 m"}
    result = run_campaign(closed_loop_case, cases, out, workers=workers, scheduler=scheduler, resume=resume,
                          tally=SuccessTally(controllers), progress=progress, connect_timeout_s=connect_timeout_s,
                          extra_summary={"settings": settings}, preload=("singletrack.analysis.compare",),
                          worker_plugins=(SolverCachePlugin(),))
    campaign_report(out)
    return result
