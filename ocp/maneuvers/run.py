"""`run_maneuver`: solve a maneuver by name, refining the mesh until the solution verifies.

Mesh refinement (`run_maneuver`)
--------------------------------
After a successful solve the controls are re-simulated with CVODES from
each node, once per mesh (`singletrack.ocp.verification.check_result` on
the time-domain result, which also sets ``verified``); the intervals whose
local position deviation exceeds 1 cm or whose roll deviation exceeds
0.5 deg (the issue's criteria) are split (`singletrack.ocp.mesh.refine_fractions`:
into the fewest equal parts that bring the error below the tolerance at the
scheme's order), the others kept, until every interval is within both
tolerances; each mesh is warm-started from the coarser solution.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import fields, replace

import numpy as np

from singletrack.errors import ConfigError
from singletrack.ocp.maneuvers.guesses import spatial_guess
from singletrack.ocp.maneuvers.laps import build_maneuver, time_domain_lap
from singletrack.ocp.maneuvers.models import maneuver_model
from singletrack.ocp.maneuvers.options import ManeuverOptions
from singletrack.ocp.maneuvers.progress import IpoptIteration, ipopt_progress
from singletrack.ocp.mesh import refine_fractions, set_mesh
from singletrack.ocp.ocp import InitialGuess
from singletrack.ocp.result import OCPResult
from singletrack.ocp.verification import VerifyOptions, check_result
from singletrack.status import SolveStatus

__all__ = ["run_maneuver"]


def run_maneuver(name: str, *, initial_guess: InitialGuess | OCPResult | None = None,
                 progress: Callable[[int, IpoptIteration], None] | None = None, **options) -> OCPResult:
    """Solve maneuver ``name`` (see `MANEUVERS`), refining the mesh until the solution verifies.

    The report (``solution.nc``, figures, ``result.json``) is written by
    `singletrack.analysis.maneuver_report.write_report` (analysis sits above ocp).

    Mesh refinement (``refine``, default on): after each successful solve
    the controls are re-simulated once (CVODES, interval by interval, in
    time; this also sets ``result.verified``); while the position or roll
    deviation exceeds its tolerance, the intervals that exceed it are split
    (module docstring; the mesh stays non-uniform, at most ``max_N``
    intervals) and the OCP is re-solved from the coarser solution,
    interpolated onto the finer mesh.  ``result.stats["mesh_history"]``
    lists each mesh's ``N, status, final_time_s, iterations, solve_time_s,
    verify_position_m, verify_roll_deg`` (and ``split_intervals`` where it
    refined); ``result.stats["total_solve_time_s"]`` sums the solves.  The
    last result is returned (verified or not: its history says which).
    ``result.verification.interval_deviation`` is in units of the
    tolerances (``<= 1``: the interval meets both).

    Parameters
    ----------
    name : str
    initial_guess : InitialGuess or OCPResult, optional
        Start of the first (coarsest) solve of the augmented model (states
        ``base states + tau``, controls ``base controls + nu``), in place of
        the default guess of ``options.guess``; e.g. a feedback controller's
        lap (`singletrack.analysis.maneuver_report.trajectory_guess`).
    progress : callable(N, IpoptIteration), optional
        Receives each Ipopt iteration as it happens, with the mesh ``N`` it belongs to
        (`singletrack.ocp.maneuvers.progress.ipopt_progress`; ``solver="ipopt"`` only).
    **options
        Fields of `ManeuverOptions`; unknown names raise `ConfigError`.

    Returns
    -------
    OCPResult
        In time, of `maneuver_model` (the augmented motorcycle for the laps,
        also when solved in the spatial formulation: `time_domain_lap`);
        ``result.verify(maneuver_model(name))`` re-simulates it.
    """
    known = {f.name for f in fields(ManeuverOptions)}
    bad = sorted(set(options) - known)
    if bad:
        raise ConfigError(f"run_maneuver: unknown options {bad}; accepted: {sorted(known)}")
    opts = replace(ManeuverOptions(), **options)
    ocp, model, guess = build_maneuver(name, opts)
    spatial = name != "lane-change" and opts.formulation == "spatial"
    md = maneuver_model(name, opts)
    if initial_guess is not None:
        guess = spatial_guess(model, initial_guess) if spatial else initial_guess
    solver_opts = {"max_iter": opts.max_iter}
    if opts.homotopy:
        track, _, _ = build_maneuver(name, opts, tracking_time=float(guess.t_final))
        with _progress(progress, opts, N=opts.N) as extra:
            first = track.solve(opts.solver, {**solver_opts, **extra}, initial_guess=guess)
        if first.success:
            guess = first
    history, total = [], 0.0
    N = opts.N
    tol_scale = _tolerance_scale(md, opts)
    while True:
        with _progress(progress, opts, N=N) as extra:
            # verify=False: the one re-simulation per mesh is below, in time, on the model of the result
            raw = ocp.solve(opts.solver, {**solver_opts, **extra}, initial_guess=guess, verify=False)
        res = time_domain_lap(raw, model, opts, name) if spatial else raw
        total += res.solve_time_s
        entry = {"N": N, "status": res.status.value, "final_time_s": res.t_final, "iterations": res.iterations,
                 "solve_time_s": res.solve_time_s, "verify_position_m": None, "verify_roll_deg": None}
        history.append(entry)
        if not res.success:
            break
        res = replace(res, **check_result(res, md, _u_scale(ocp, res, spatial), VerifyOptions(),
                                          interval_scale=tol_scale))
        d = res.verification.max_state_deviation_by_name
        pos, roll = max(d["X"], d["Y"]), math.degrees(d["phi_b"])
        entry.update(verify_position_m=pos, verify_roll_deg=roll)
        if not opts.refine or (pos < opts.position_tol and roll < opts.roll_tol_deg):
            break
        fractions = refine_fractions(ocp.fractions, res.verification.interval_deviation, 1.0,
                                     order=_scheme_order(opts))
        entry["split_intervals"] = int(np.sum(res.verification.interval_deviation > 1.0))
        if fractions.size > opts.max_N or fractions.size == N:  # == N: an error exactly at its tolerance
            break
        N = int(fractions.size)
        ocp, _, _ = build_maneuver(name, replace(opts, N=N))
        set_mesh(ocp, fractions)
        guess = raw
    message = res.message
    if res.status is SolveStatus.INFEASIBLE:
        message = (f"{name}: no feasible motion found within a corridor of +-{opts.corridor:g} m, |phi_b| <= "
                   f"{opts.phi_max_deg:g} deg, |phi_s| <= {opts.steer_max_deg:g} deg, |omega_sigma| <= "
                   f"{opts.steer_rate_max:g} 1/s (solver: {res.message}; constraint violation "
                   f"{res.constraint_violation:.3g} at N = {N})")
    return replace(res, message=message, stats=dict(res.stats, mesh_history=history, total_solve_time_s=total))


def _progress(progress, opts: ManeuverOptions, N: int):
    """`ipopt_progress` with the mesh size bound in (no-op without ``progress`` or for other solvers)."""
    if progress is None or opts.solver != "ipopt":
        return ipopt_progress(None)
    return ipopt_progress(lambda it: progress(N, it))


def _tolerance_scale(md, opts: ManeuverOptions) -> np.ndarray:
    """Per-state divisors making an interval's local error ``<= 1`` exactly when it meets both tolerances.

    ``X, Y``: ``position_tol`` (m); ``phi_b``: ``roll_tol_deg`` (as rad); every other state: inf (not a
    refinement criterion).
    """
    tol = {"X": opts.position_tol, "Y": opts.position_tol, "phi_b": math.radians(opts.roll_tol_deg)}
    return np.array([tol.get(n, math.inf) for n in md.state_names])


def _u_scale(ocp, res: OCPResult, spatial: bool) -> np.ndarray:
    """Control scales of ``res`` for the chattering test: the OCP's, and for a spatial lap ``nu``'s mean rate."""
    if not spatial:
        return ocp.u_scale
    tau = res.state("tau")
    return np.append(ocp.u_scale, abs(float(tau[-1] - tau[0])) / max(res.t_final, 1e-12))


def _scheme_order(opts: ManeuverOptions) -> int:
    """Global order of the transcription (`singletrack.ocp.transcription`): Radau ``2d - 1``, else 4."""
    return 2 * opts.degree - 1 if opts.transcription == "radau" else 4

