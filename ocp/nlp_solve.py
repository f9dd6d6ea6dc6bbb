"""`OCP.solve`'s machinery: the solver built once and reused, warm re-solves, the result and its verification.

`solve_ocp` keeps, per OCP, the NLP pieces of each builder and one CasADi
``nlpsol`` per (builder, solver, options, warm or cold start) in
``ocp._solvers``; the OCP empties it when its structure changes (a
constraint, a cost, a parameter declared).  What may change between solves
without a rebuild is passed at call time: the variable bounds
(`singletrack.ocp.stages.variable_bounds`, recomputed from the OCP's bounds
on every solve), the parameter values (CasADi's ``p``), the initial point
and the multipliers.  Ipopt's warm-start options
(`WARM_IPOPT`: ``warm_start_init_point``, its pushes, ``mu_init = 1e-6``, the adaptive barrier) are
construction options, so the first warm re-solve builds a second solver
(cheap: it reuses the NLP and its derivative Functions) and later ones
reuse it.

Ipopt gets the per-stage derivatives (`singletrack.ocp.stage_derivatives`)
through its ``grad_f``/``jac_g``/``hess_lag`` options.  CasADi's FATROP
plugin has no such options: with ``compile=True`` it gets them through an
external oracle library (`singletrack.ocp.fatrop_oracle`, compiled once per
mesh); without, FATROP differentiates the mapped MX NLP itself (slower).
"""

from __future__ import annotations

import time
from dataclasses import replace

import casadi as ca
import numpy as np

from singletrack._validate import one_of
from singletrack.errors import ConfigError
from singletrack.ocp.fatrop_oracle import fatrop_oracle
from singletrack.ocp.mesh import mesh_nodes
from singletrack.ocp.result import OCPResult, status_from_stats
from singletrack.ocp.solvers import FATROP_RETURN_FLAGS, SOLVERS, fatrop_option_error
from singletrack.ocp.stages import build_staged, check_bounds, variable_bounds
from singletrack.ocp.verification import VerifyOptions, check_result
from singletrack.status import SolveStatus

__all__ = ["solve_ocp", "ocp_pieces", "WARM_IPOPT", "LONG_MESH_INTERVALS"]


def ocp_pieces(ocp, builder: str = "stages", compile: bool = False) -> dict:
    """The NLP pieces of ``ocp`` for ``builder`` (built once and kept in ``ocp._solvers``, as `solve_ocp` does)."""
    key = ("pieces", builder, bool(compile))
    if key not in ocp._solvers:
        ocp._solvers[key] = build_staged(ocp, compile=compile) if builder == "stages" else ocp._build()
    return ocp._solvers[key]


#: Ipopt options of a warm re-solve (primal and dual start).  ``mu_strategy = "adaptive"``: re-solved from the
#: unconstrained lane change, an entry-speed bound that becomes active took 16-23 iterations with the monotone
#: barrier from mu_init, 8-14 adaptive (bench/ocp_parametric.py, issue 15); moving a bound that is already active
#: (``--chain``) the monotone barrier was 1-5 iterations better.  ``mu_strategy = "monotone"`` restores it.
WARM_IPOPT = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-9, "warm_start_mult_bound_push": 1e-9,
              "mu_init": 1e-6, "mu_strategy": "adaptive"}

#: From this many intervals Ipopt's MUMPS runs without its MC64 scaling (``mumps_scaling = 0``) unless
#: the caller sets ``mumps_scaling`` or another ``linear_solver``.  MC64 scales the KKT matrix once by a
#: matching's duals, and along a chain of mesh intervals those grow linearly: on agile-eight-laptime
#: the symmetric factors reach 10^+-64 at N = 100, 10^+-128 at 200 and 10^+-255 at 400, so a pivot
#: (a product of two factors) leaves the double range (10^+-308) from about N = 240.  At N = 400 the
#: default then made 1.7 million delayed pivots and did not finish one iteration in 5.5 min CPU; with
#: the scaling off it factors once per iteration and N = 400 and 1000 solve (docs/reproduction.md,
#: "OCP at scale, sixth session").  Below this N the default is kept: switching changes Ipopt's path
#: and, on the non-convex laps, the local optimum reached (2e-6 at N = 40).
LONG_MESH_INTERVALS = 240


def _solver_options(ocp, pc, solver, options, verbose, warm, expand):
    """CasADi nlpsol options for ``solver``; a string instead when this CasADi build cannot run it."""
    if not ca.has_nlpsol(solver):
        return f"CasADi build has no nlpsol plugin {solver!r}"
    options = dict(options)
    if solver == "ipopt":
        ipopt = {"print_level": 5 if verbose else 0, "sb": "yes"}
        if warm:
            ipopt.update(WARM_IPOPT)
        if ocp.N >= LONG_MESH_INTERVALS and options.get("linear_solver", "mumps") == "mumps":
            ipopt["mumps_scaling"] = 0  # overridden by an explicit mumps_scaling in ``options``
        ipopt.update(options)
        opts = {"ipopt": ipopt, "print_time": False, "expand": expand}
        if pc.get("derivatives"):
            opts.update(pc["derivatives"])
        return opts
    if solver == "fatrop":
        why = fatrop_option_error(options)
        if why is not None:
            raise ConfigError(f"solve: fatrop rejected an option in {sorted(options)}: {why}")
        fat = {"print_level": 5 if verbose else 0}
        fat.update(options)
        equality = [bool(lo == hi) for lo, hi in zip(pc["lbg"], pc["ubg"])]
        return {"fatrop": fat, "structure_detection": "manual", "N": ocp.N, "nx": pc["nx"], "nu": pc["nu"],
                "ng": pc["ng"], "equality": equality, "print_time": False, "expand": expand}
    opts = {"print_time": False, "print_header": verbose, "print_iteration": verbose, "print_status": verbose}
    qp_opts = {}
    qpsol = options.get("qpsol", "qpoases")
    if not ca.has_conic(qpsol):
        return f"CasADi build has no conic plugin {qpsol!r}"
    if qpsol == "qpoases":
        qp_opts = {"printLevel": "none", "error_on_fail": False}
    elif qpsol == "hpipm":
        qp_opts = {"N": ocp.N, "nx": pc["nx"], "nu": pc["nu"], "ng": pc["ng"], "error_on_fail": False,
                   "hpipm": {"iter_max": 200}, "print_time": False}
    qp_opts.update(options.pop("qpsol_options", {}))
    opts.update({"qpsol": qpsol, "qpsol_options": qp_opts, "error_on_fail": False})
    opts.update(options)
    return opts


def solve_ocp(ocp, solver, options, initial_guess, *, warm_start, verbose, feasibility_tol, builder, compile,
              verify) -> OCPResult:
    """`OCP.solve` (see there for the arguments)."""
    if solver not in SOLVERS:
        raise ConfigError(f"solve: solver = {solver!r}; accepted: {', '.join(map(repr, SOLVERS))}")
    one_of("solve: builder", builder, ("stages", "expanded"))
    if not (isinstance(verify, (bool, VerifyOptions))):
        raise ConfigError(f"solve: verify = {verify!r}; accepted: True, False or a VerifyOptions")
    vopts = VerifyOptions() if verify is True else (verify or None)
    options = dict(options or {})
    check_bounds(ocp)
    pval = ocp.params.nlp_value()  # ConfigError naming a parameter without a value
    if builder == "expanded" and len(ocp.params):
        raise ConfigError("solve: builder = 'expanded' with parameters; accepted: builder = 'stages'")
    pc = dict(ocp_pieces(ocp, builder, compile))
    pc["lbw"], pc["ubw"], _ = variable_bounds(ocp, pc["nT"], pc["nc"], pc["nz"])  # the bounds of now
    wscale = pc["wscale"]
    guess = initial_guess
    last = ocp._last
    if guess is None and warm_start and last is not None and last.w is not None and np.all(np.isfinite(last.w)):
        guess = last
    w0 = ocp._guess_vector(pc, guess) / wscale
    lam_x0 = lam_g0 = None
    if isinstance(guess, OCPResult) and guess.layout == pc["layout"] and guess.w is not None \
            and np.all(np.isfinite(guess.w)):
        w0 = np.asarray(guess.w, float) / wscale
        lam_x0, lam_g0 = guess.lam_x, guess.lam_g
    w0 = np.clip(w0, pc["lbw"], pc["ubw"])
    warm = lam_x0 is not None and lam_g0 is not None and warm_start
    # legacy: one SX graph of the whole NLP; CVODES steps cannot be expanded.  Stages: already SX per stage.
    expand = builder == "expanded" and not (ocp.transcription.method == "multiple-shooting"
                                            and ocp.transcription.integrator == "cvodes")
    skey = ("nlpsol", builder, bool(compile), solver, repr(sorted(options.items())), bool(verbose),
            warm and solver == "ipopt")
    t_build = 0.0
    if skey not in ocp._solvers:
        opts = _solver_options(ocp, pc, solver, options, verbose, warm, expand)
        if isinstance(opts, str):
            return _failed(ocp, pc, w0, pval, solver, opts)
        tb = time.perf_counter()
        nlp = pc["nlp"]
        if solver == "fatrop" and compile and pc.get("stage_pieces") is not None:
            nlp = _fatrop_nlp(ocp, builder, pc)
            if isinstance(nlp, ca.Function):
                opts["calc_lam_p"] = False  # the oracle has no parameter derivatives
        try:
            ocp._solvers[skey] = ca.nlpsol("ocp", solver, nlp, opts)
        except RuntimeError as exc:
            text = str(exc)
            if "option" in text.lower():
                raise ConfigError(f"solve: option rejected by {solver!r}: {text.strip().splitlines()[-1]}") from None
            return _failed(ocp, pc, w0, pval, solver, f"nlpsol construction failed: {text.strip().splitlines()[-1]}")
        t_build = time.perf_counter() - tb
    S = ocp._solvers[skey]
    args = dict(x0=w0, lbx=pc["lbw"], ubx=pc["ubw"], lbg=pc["lbg"], ubg=pc["ubg"])
    if "p" in pc["nlp"]:
        args["p"] = pval
    if warm:
        args.update(lam_x0=np.asarray(lam_x0) * wscale, lam_g0=lam_g0)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        sol = S(**args)
        err = None
    except RuntimeError as exc:
        sol, err = None, str(exc).strip().splitlines()[-1] if str(exc).strip() else repr(exc)
    wall = time.perf_counter() - t0
    stats = dict(S.stats())
    stats["t_proc_solve"] = time.process_time() - c0  # CPU s of this process: robust on a shared machine
    stats["t_wall_nlpsol_build"] = t_build  # 0 when the solver was reused
    stats["warm_start"] = bool(warm)
    if stats.get("return_status") == "Invalid_Option":
        raise ConfigError(f"solve: Ipopt rejected an option in {sorted(options)}")
    if sol is None:
        return _failed(ocp, pc, w0, pval, solver, f"solver raised: {err}", stats=stats, wall=wall)
    wt = np.array(sol["x"]).ravel()
    viol = _violation(pc, wt, np.array(sol["g"]).ravel())
    status, msg = status_from_stats(solver, stats, viol, feasibility_tol)
    flag = stats.get("fatrop", {}).get("return_flag") if solver == "fatrop" else None
    if flag in FATROP_RETURN_FLAGS:  # CasADi's "return_status" is a bare number for FATROP
        msg, status = FATROP_RETURN_FLAGS[flag]
    if status.success and viol > max(feasibility_tol, 1e-4):
        status, msg = SolveStatus.SOLVER_ERROR, f"{msg} (but constraint violation {viol:.3g})"
    res = _result(ocp, pc, wt, float(sol["f"]), status, msg, solver, stats, wall, viol,
                  np.array(sol["lam_x"]).ravel() / wscale, np.array(sol["lam_g"]).ravel())
    if res.success and vopts is not None:
        res = replace(res, **check_result(res, ocp.model, ocp.u_scale, vopts))
    ocp._last = res
    return res


def _fatrop_nlp(ocp, builder, pc):
    """FATROP's NLP with the per-stage derivatives (`singletrack.ocp.fatrop_oracle`), built once per OCP.

    The MX NLP itself where no compiler works (FATROP then differentiates it, slower).
    """
    okey = ("fatrop_oracle", builder)
    if okey not in ocp._solvers:
        ocp._solvers[okey] = fatrop_oracle(pc["stage_pieces"])
    return ocp._solvers[okey] if ocp._solvers[okey] is not None else pc["nlp"]


def _violation(pc, wt, gv) -> float:
    v = 0.0
    if wt.size:
        v = max(v, float(np.max(np.maximum(pc["lbw"] - wt, 0))), float(np.max(np.maximum(wt - pc["ubw"], 0))))
    if gv.size:
        v = max(v, float(np.max(np.maximum(pc["lbg"] - gv, 0))), float(np.max(np.maximum(gv - pc["ubg"], 0))))
    return v if np.isfinite(v) else float("inf")


def _failed(ocp, pc, w0, pval, solver, msg, stats=None, wall=0.0) -> OCPResult:
    nlp = pc["nlp"]
    ins = [nlp["x"]] + ([nlp["p"]] if "p" in nlp else [])
    f = ca.Function("fg", ins, [nlp["f"], nlp["g"]])
    try:
        fv, gv = (np.array(v).ravel() for v in f(w0, *([pval] if "p" in nlp else [])))
        cost, viol = float(fv[0]), _violation(pc, w0, gv)
    except RuntimeError:
        cost, viol = float("nan"), float("inf")
    return _result(ocp, pc, w0, cost, SolveStatus.SOLVER_ERROR, msg, solver, stats or {}, wall, viol, None, None)


def _result(ocp, pc, wt, cost, status, msg, solver, stats, wall, viol, lam_x, lam_g) -> OCPResult:
    N, nx, nu = ocp.N, ocp.model.nx, ocp.model.nu
    w = wt * pc["wscale"]
    X, U, i, T = [], [], 0, ocp.t_final
    for k in range(N + 1):
        s = w[i:i + pc["nxs"]]
        X.append(s[:nx])
        if pc["nT"]:
            T = float(s[nx])
        i += pc["nxs"]
        if k < N:
            U.append(w[i:i + nu])
            i += nu + pc["nz"]
    keep = {k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))}
    # FATROP's own timers and counters (stats["fatrop"]: compute_sd_time, eval_hess_time, ...) as "fatrop.<key>"
    for k, v in stats.items():
        if isinstance(v, dict):
            keep.update({f"{k}.{kk}": vv for kk, vv in v.items() if isinstance(vv, (int, float, str, bool))})
    iters = int(stats.get("iter_count", stats.get("iterations", {}).get("iter", [0])[-1]
                           if isinstance(stats.get("iterations"), dict) and stats["iterations"].get("iter")
                           else 0))
    t = np.linspace(0.0, float(T), N + 1) if ocp.uniform else float(T) * mesh_nodes(ocp.fractions)
    return OCPResult(
        status=status, message=str(msg), solver=solver, transcription=ocp.transcription.label,
        t=t, x=np.array(X), u=np.array(U).reshape(N, nu),
        t_final=float(T), cost=float(cost), iterations=iters, solve_time_s=float(wall),
        constraint_violation=float(viol), state_names=tuple(ocp.model.state_names),
        control_names=tuple(ocp.model.control_names), p=ocp.p.copy(), stats=keep, w=w,
        lam_x=lam_x, lam_g=lam_g, layout=pc["layout"], path_function=ocp._path_function(),
        x_scale=ocp.x_scale.copy(), path_q=ocp.params.columns_value() if len(ocp.params) else None,
    )


