"""Whether a solved OCP is a trajectory of the model: re-simulation, chattering, captured integrator warnings.

A solver's "solved" says the NLP's KKT conditions hold; it does not say the
transcribed trajectory is one the model follows (a too-coarse mesh, an
integrator that fails on the optimal controls) or that the controls are
resolved by the mesh (chattering).  `check_result` runs after a
successful `OCP.solve` and sets ``OCPResult.verified``:

``verified = True`` iff
  * the interval-wise CVODES re-integration of `OCPResult.verify` finished
    on every interval, and
  * its max local deviation, each state divided by its scale, is at most
    ``VerifyOptions.state_tol``, and
  * no control chatters (below), and
  * with ``path_tol`` given, the path rows on the re-integrated trajectory
    are violated by at most it.

Chattering test
---------------
For a control sequence ``u_0..u_{N-1}`` let ``TV = sum_k |u_{k+1} - u_k|``
(its total variation on the mesh) and ``TV_2`` the larger of the total
variations of the two half meshes ``u_0, u_2, u_4, ...`` and ``u_1, u_3,
...``.  On every monotone stretch the discrete total variation is the
stretch's range, whatever the sampling, so a control that the mesh
resolves (smooth, or bang-bang with few switches) has ``TV ~ TV_2`` (ratio
1 up to the extrema falling between the half mesh's nodes).  A control
that reverses from node to node (12 -> 14 -> 10 -> 14) has ``TV_2`` of the
order of the drift only, and ``TV`` of N times the amplitude.  The control
chatters when

    ``TV > CHATTER_RATIO * TV_2``  and  ``TV - TV_2 > CHATTER_FLOOR * u_scale``.

``CHATTER_RATIO = 2``: at least half of the variation comes from
node-to-node reversals that the half mesh does not see.  A resolved control
stays near 1: each extremum lowers ``TV_2`` against ``TV`` by at most twice
the change of u over one interval, small where the mesh resolves u.  ``CHATTER_FLOOR = 1e-4`` (in units of the control's
scale): ripple below that is solver noise, not a solution feature.

Integrator warnings
-------------------
CVODES reports failures (``CV_TOO_MUCH_WORK``, ``t + h = t``, ...) through
CasADi, which prints them to Python's ``sys.stderr`` (its uerr stream), and
C code may write to file descriptor 2 directly; `captured_stderr` redirects
both (``sys.stderr`` to a buffer, descriptor 2 to a temporary file) around
the call and returns their lines; ``OCPResult.warnings`` keeps the first
`MAX_WARNING_LINES` distinct ones (repeats counted) and the number of the rest.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from singletrack._native import captured_stderr
from singletrack._validate import positive
from singletrack.errors import ConfigError

__all__ = ["VerifyOptions", "CHATTER_RATIO", "CHATTER_FLOOR", "chattering", "captured_stderr", "check_result"]

CHATTER_RATIO = 2.0
CHATTER_FLOOR = 1e-4
#: distinct integrator lines kept in ``OCPResult.warnings`` (a failing CVODES run prints ~1e4-1e5 lines)
MAX_WARNING_LINES = 20


@dataclass(frozen=True)
class VerifyOptions:
    """What `check_result` accepts as a verified solution.

    Attributes
    ----------
    state_tol : float
        Max local re-integration deviation, in units of each state's scale
        (`OCP` ``x_scale``).  Default 1e-2: a node state off by 1 % of the
        state's typical magnitude is not the model's trajectory any more
        (the maneuvers' converged meshes are at ~1e-4 and below).
    path_tol : float or None
        Max path-row violation on the re-integrated trajectory, in the
        rows' own units; None (default) reports it without testing it (the
        rows carry different units, there is no unit-free default).
    resolution : int
        Points per interval for that path check (`OCPResult.verify`).
    """

    state_tol: float = 1e-2
    path_tol: float | None = None
    resolution: int = 4

    def __post_init__(self) -> None:
        positive("VerifyOptions.state_tol", self.state_tol)
        if self.path_tol is not None:
            positive("VerifyOptions.path_tol", self.path_tol)


def _tv(a: np.ndarray) -> float:
    return float(np.sum(np.abs(np.diff(a)))) if a.size > 1 else 0.0


def chattering(u: np.ndarray, names, u_scale=None) -> dict:
    """Per control: ``(TV, TV_2, chatters)`` of the test in the module docstring.

    Parameters
    ----------
    u : numpy.ndarray, shape (N, n_u)
    names : sequence of str, length n_u
    u_scale : array_like, shape (n_u,), optional (default 1)

    Returns
    -------
    dict of str -> dict with keys ``tv``, ``tv_half``, ``chatters``
    """
    u = np.atleast_2d(np.asarray(u, dtype=float))
    sc = np.ones(u.shape[1]) if u_scale is None else np.asarray(u_scale, dtype=float).reshape(-1)
    out = {}
    for j, name in enumerate(names):
        a = u[:, j]
        tv = _tv(a)
        tv2 = max(_tv(a[0::2]), _tv(a[1::2]))
        chat = bool(a.size >= 4 and tv > CHATTER_RATIO * tv2 and tv - tv2 > CHATTER_FLOOR * sc[j])
        out[str(name)] = {"tv": tv, "tv_half": tv2, "chatters": chat}
    return out


def check_result(result, model, u_scale, options: VerifyOptions, interval_scale=None) -> dict:
    """The fields `OCP.solve` sets after a successful solve (``verified``, ``verification``, ``chattering``, ...).

    Parameters
    ----------
    result : OCPResult
    model : Model
        The OCP's model.
    u_scale : numpy.ndarray, shape (n_u,)
    options : VerifyOptions
    interval_scale : array_like, shape (n_x,), optional
        Per-state divisors of the returned ``verification.interval_deviation``
        in place of ``result.x_scale`` (``inf`` leaves a state out), e.g. the
        refinement tolerances of `singletrack.ocp.maneuvers.run_maneuver`, so
        that ``interval_deviation <= 1`` says "this interval is within its
        tolerances" from the same one re-simulation.  ``verified`` and
        ``max_state_deviation`` are unchanged (in units of ``result.x_scale``).
    """
    reasons = []
    target = result
    if interval_scale is not None:
        sc = np.asarray(interval_scale, dtype=float).reshape(-1)
        if sc.size != len(result.state_names) or not np.all(sc > 0):
            raise ConfigError(f"check_result: interval_scale has {sc.size} entries (all > 0 required); "
                              f"accepted: {len(result.state_names)} positive divisors")
        target = replace(result, x_scale=sc)
    with captured_stderr() as lines:
        try:
            v = target.verify(model, resolution=options.resolution)
        except RuntimeError as exc:  # pragma: no cover - verify catches the integrator's own failures
            v = None
            reasons.append(f"re-simulation raised: {str(exc).strip().splitlines()[-1]}")
    if v is not None and interval_scale is not None:  # the scaled maximum in result.x_scale's units again
        own = np.ones(sc.size) if result.x_scale is None else np.asarray(result.x_scale, dtype=float)
        dev = np.array([v.max_state_deviation_by_name[n] for n in result.state_names])
        v = replace(v, max_state_deviation=float(np.max(dev / own)) if dev.size else 0.0)
    chat = chattering(result.u, result.control_names, u_scale)
    if v is not None:
        if not np.isfinite(v.max_state_deviation):
            reasons.append("re-integration failed on some interval")
        elif v.max_state_deviation > options.state_tol:
            reasons.append(f"state deviation {v.max_state_deviation:.3g} (scaled) > {options.state_tol:g}")
        if options.path_tol is not None and not v.max_path_violation <= options.path_tol:
            reasons.append(f"path violation {v.max_path_violation:.3g} > {options.path_tol:g}")
    bad = [n for n, c in chat.items() if c["chatters"]]
    if bad:
        reasons.append(f"chattering controls: {', '.join(bad)}")
    return {"verified": not reasons, "verification": v, "chattering": chat, "warnings": _summary(lines),
            "verify_reasons": tuple(reasons)}


def _summary(lines: list[str], keep: int = MAX_WARNING_LINES) -> tuple[str, ...]:
    """The first ``keep`` distinct lines, then one line counting the rest (CVODES repeats itself by the thousand)."""
    seen: dict[str, int] = {}
    for ln in lines:
        seen[ln] = seen.get(ln, 0) + 1
    out = [ln if n == 1 else f"{ln} [x{n}]" for ln, n in list(seen.items())[:keep]]
    if len(seen) > keep:
        out.append(f"... {len(seen) - keep} more distinct lines ({len(lines)} lines in all)")
    return tuple(out)
