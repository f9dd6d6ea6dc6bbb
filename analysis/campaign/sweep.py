"""Sweeps: one case per value of one parameter, on the campaign engine (issue 17).

Two kinds:

* ``"topp"``: the TOPP lap time of a named path (`singletrack.analysis.topp_report.build_problem`,
  `singletrack.ocp.topp.solve_topp`) against ``mu`` (the point mass's friction coefficient or the
  motorcycle's road-friction factor on the tire peaks) or ``grid`` (stages).
* ``"ocp"``: the minimum-time lap of a maneuver OCP (`singletrack.analysis.maneuver_report.solve_maneuver`)
  against a numeric field of `singletrack.ocp.maneuvers.ManeuverOptions`: ``corridor`` (the
  corridor half width w, m), ``slip_margin`` (the share of the tire peaks the slips may use),
  ``phi_max_deg``, ``steer_max_deg``, ``steer_rate_max``, ``v_min``; or against a parameter of the
  motorcycle (`MODEL_PARAMETERS`) through `ManeuverOptions.parameters`: ``friction_scale`` (a
  factor on the tire laws' force gains, so on their peak force-to-load ratios at the same peak
  slips; `singletrack.ocp.maneuvers.models.maneuver_params`) or ``h_b`` (the CoG height, m).  The
  fixed setting ``parameters`` (``(name, value)`` pairs) overrides other parameters in every case.

Case ids are ``<kind>/<parameter>/<i>`` (``i`` the value's index); ``summary.json`` adds
``success_rate`` (keyed by the kind, the solves that succeeded, exact binomial ci95) and
``sweep``: per value, the status and the lap time.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from singletrack._validate import integer, nonnegative
from singletrack.analysis.campaign.engine import DEFAULT_CONNECT_TIMEOUT_S, CampaignResult, run_campaign
from singletrack.analysis.campaign.report import campaign_report
from singletrack.analysis.campaign.spec import Case
from singletrack.analysis.campaign.store import STATUS_DONE
from singletrack.analysis.campaign.summary import binomial_ci95
from singletrack.errors import ConfigError

__all__ = ["SWEEP_KINDS", "SWEEP_PARAMETERS", "MODEL_PARAMETERS", "sweep_values", "sweep_cases", "topp_case",
           "ocp_case", "SweepTally", "run_sweep"]

SWEEP_KINDS = ("topp", "ocp")
#: Parameters each kind sweeps (module docstring).
#: Parameters of the motorcycle an OCP sweep varies through `ManeuverOptions.parameters`.
MODEL_PARAMETERS = ("friction_scale", "h_b")
SWEEP_PARAMETERS = {"topp": ("mu", "grid"),
                    "ocp": ("corridor", "slip_margin", "phi_max_deg", "steer_max_deg", "steer_rate_max", "v_min",
                            *MODEL_PARAMETERS)}
#: Fixed settings each kind accepts (with their defaults).
SWEEP_FIXED = {"topp": {"path": "eight", "model": "point-mass", "mu": None, "grid": 400, "method": "reachability",
                        "periodic": False},
               "ocp": {"maneuver": "eight-laptime", "N": 40, "max_iter": 2000, "refine": False,
                       "guess": "kinematic", "parameters": ()}}


def sweep_values(values=None, value_range=None, samples: int | None = None) -> list[float]:
    """The grid of a sweep: ``values`` as given, or ``samples`` points evenly on ``value_range = (low, high)``."""
    if (values is None) == (value_range is None):
        raise ConfigError("sweep values: both or neither of values and a range; accepted: values, or a range "
                          "(low, high) with samples")
    if values is not None:
        out = [float(v) for v in values]
        if not out:
            raise ConfigError("sweep values = []; accepted: one or more numbers")
    else:
        lo, hi = (float(v) for v in value_range)
        n = integer("samples", samples, minimum=1)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ConfigError(f"sweep range = ({lo!r}, {hi!r}); accepted: finite low <= high")
        out = [lo] if n == 1 else [float(v) for v in np.linspace(lo, hi, n)]
    for v in out:
        if not math.isfinite(v):
            raise ConfigError(f"sweep value {v!r}; accepted: finite numbers")
    if len(set(out)) != len(out):
        raise ConfigError(f"sweep values {out}; accepted: each value once")
    return out


def sweep_cases(kind: str, parameter: str, values, *, seed: int = 0, **fixed) -> list[Case]:
    """One case per value (module docstring), each checked before anything runs.

    ``fixed`` are the kind's other settings (`SWEEP_FIXED`); a value is validated by building the
    options it makes (`ManeuverOptions`, the TOPP's friction limits), so an impossible value (a
    negative corridor, ``mu <= 0``) is a `ConfigError` here.
    """
    if kind not in SWEEP_KINDS:
        raise ConfigError(f"sweep kind = {kind!r}; accepted: {', '.join(SWEEP_KINDS)}")
    if parameter not in SWEEP_PARAMETERS[kind]:
        raise ConfigError(f"sweep parameter = {parameter!r} for kind {kind!r}; accepted: "
                          f"{', '.join(SWEEP_PARAMETERS[kind])}")
    unknown = set(fixed) - set(SWEEP_FIXED[kind])
    if unknown:
        raise ConfigError(f"sweep settings {sorted(unknown)} for kind {kind!r}; accepted: {sorted(SWEEP_FIXED[kind])}")
    base = {**SWEEP_FIXED[kind], **{k: v for k, v in fixed.items() if v is not None}}
    if kind == "ocp":
        base["parameters"] = _fixed_parameters(base["parameters"], parameter)
    values = [float(v) for v in values]
    seed = integer("seed", seed, minimum=0)
    cases = []
    for i, v in enumerate(values):
        params = {"kind": kind, "parameter": parameter, "value": v, **base,
                  parameter: int(v) if parameter == "grid" else v}
        _check(kind, params)
        cases.append(Case(f"{kind}/{parameter}/{i:04d}", params, seed))
    return cases


def _check(kind: str, params: dict) -> None:
    if kind == "topp":
        from singletrack.analysis.topp_report import PATHS
        from singletrack.ocp.topp.constraints import point_mass_constraints

        if params["path"] not in PATHS:
            raise ConfigError(f"path = {params['path']!r}; accepted: {', '.join(PATHS)}")
        if params["model"] not in ("point-mass", "motorcycle"):
            raise ConfigError(f"model = {params['model']!r}; accepted: 'point-mass', 'motorcycle'")
        if params["mu"] is not None:
            point_mass_constraints(float(params["mu"]))  # mu in (0, MU_MAX]: the same rule for both models
        if params["parameter"] == "grid" and float(params["value"]) != int(params["value"]):
            raise ConfigError(f"grid = {params['value']!r}; accepted: integers >= 2")
        integer("grid", params["grid"], minimum=2)
    else:
        from singletrack.analysis.maneuver_report import GUESSES
        from singletrack.ocp.maneuvers import MANEUVERS

        if params["maneuver"] not in MANEUVERS:
            raise ConfigError(f"maneuver = {params['maneuver']!r}; accepted: {', '.join(MANEUVERS)}")
        if params["guess"] not in GUESSES:
            raise ConfigError(f"guess = {params['guess']!r}; accepted: {', '.join(GUESSES)}")
        _maneuver_options(params)


def _fixed_parameters(value, swept: str) -> list[list]:
    """The fixed ``parameters`` setting as JSON pairs ``[[name, value], ...]`` (names checked when the options are)."""
    pairs = value.items() if isinstance(value, dict) else value
    try:
        pairs = [[str(k), float(v)] for k, v in pairs]
    except (TypeError, ValueError):
        raise ConfigError(f"parameters = {value!r}; accepted: (name, value) pairs") from None
    if any(k == swept for k, _ in pairs):
        raise ConfigError(f"parameters = {value!r} fix the swept parameter {swept!r}; accepted: other names")
    return pairs


def _maneuver_options(params: dict):
    """The `ManeuverOptions` of an OCP case; a model parameter is checked by building its parameter sets."""
    from singletrack.ocp.maneuvers import ManeuverOptions
    from singletrack.ocp.maneuvers.models import maneuver_params

    fields = {k: params[k] for k in ("N", "max_iter", "refine")}
    pairs = [(str(k), float(v)) for k, v in params.get("parameters", ())]
    if params["parameter"] in MODEL_PARAMETERS:
        pairs.append((params["parameter"], float(params["value"])))
    else:
        fields[params["parameter"]] = float(params["value"])
    options = ManeuverOptions(**fields, parameters=tuple(pairs))
    maneuver_params(options)  # unknown names, a negative h_b, a friction scale <= 0: ConfigError before running
    return options


def topp_case(params: dict, seed: int) -> dict:
    """One TOPP solve: ``lap_time_s``, ``status``, ``success``, ``v_max_mps``, ``solve_time_s``."""
    from singletrack.analysis.topp_report import build_problem
    from singletrack.ocp.topp import solve_topp

    problem, _ = build_problem(params["path"], params["model"], params["mu"], int(params["grid"]),
                               periodic=bool(params["periodic"]))
    prof = solve_topp(problem, params["method"])
    ok = bool(prof.status.success)
    return {"parameter": params["parameter"], "value": params["value"], "status": prof.status.value,
            "success": ok, "lap_time_s": float(prof.lap_time) if ok else None,
            "v_max_mps": float(np.max(prof.v)) if ok else None, "solve_time_s": float(prof.solve_time_s),
            "infeasible_index": prof.infeasible_index}


def ocp_case(params: dict, seed: int) -> dict:
    """One maneuver OCP: ``lap_time_s`` (the final time), ``entry_speed_m_s`` (the lane change's objective),
    ``status``, ``success``, ``iterations``, ``solve_time_s``."""
    from singletrack.analysis.maneuver_report import solve_maneuver

    t0 = time.perf_counter()
    res, summary = solve_maneuver(params["maneuver"], _maneuver_options(params), guess=params["guess"])
    ok = bool(res.success)
    return {"parameter": params["parameter"], "value": params["value"], "status": str(summary["status"]),
            "success": ok, "lap_time_s": float(summary["final_time_s"]) if ok else None,
            "entry_speed_m_s": summary.get("entry_speed_m_s") if ok else None,
            "iterations": summary.get("iterations"), "solve_time_s": time.perf_counter() - t0,
            "message": str(summary.get("message", ""))[:300]}


_CASE_FN = {"topp": topp_case, "ocp": ocp_case}


class SweepTally:
    """``success_rate`` (keyed by the kind) and ``sweep`` (per value: status, lap time) of a sweep."""

    def __init__(self, kind: str, parameter: str):
        self.kind, self.parameter = kind, parameter
        self.rows: dict[str, dict] = {}

    def add(self, record) -> None:
        m = record.metrics
        self.rows[record.case_id] = {
            "value": record.params.get("value"), "status": m.get("status", "engine_failure")
            if record.status == STATUS_DONE else "engine_failure",
            "success": bool(m.get("success")) and record.status == STATUS_DONE, "lap_time_s": m.get("lap_time_s")}

    def as_dict(self) -> dict:
        rows = sorted(self.rows.values(), key=lambda r: r["value"])
        k, n = sum(r["success"] for r in rows), len(rows)
        rate = {"successes": k, "n": n, "rate": k / n if n else None, "ci95": binomial_ci95(k, n)}
        return {"success_rate": {self.kind: rate}, "sweep": {"parameter": self.parameter, "points": rows}}


def run_sweep(kind: str, parameter: str, values, out: str | Path, *, seed: int = 0, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, progress: bool = False,
              connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S, **fixed) -> CampaignResult:
    """Plan (`sweep_cases`) and run a sweep into ``out``; ``summary.json`` as `SweepTally`, ``report.html``."""
    nonnegative("connect_timeout_s", connect_timeout_s, unit="s")
    cases = sweep_cases(kind, parameter, values, seed=seed, **fixed)
    settings = {"campaign": "sweep", "kind": kind, "parameter": parameter,
                "values": [c.params["value"] for c in cases],
                "fixed": {k: v for k, v in cases[0].params.items()
                          if k not in ("kind", "parameter", "value", parameter)}}
    result = run_campaign(_CASE_FN[kind], cases, out, workers=workers, scheduler=scheduler, resume=resume,
                          tally=SweepTally(kind, parameter), progress=progress, connect_timeout_s=connect_timeout_s,
                          extra_summary={"settings": settings},
                          preload=("singletrack.analysis.topp_report",) if kind == "topp"
                          else ("singletrack.analysis.maneuver_report",))
    campaign_report(out)
    return result
