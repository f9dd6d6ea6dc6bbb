"""Algorithm 1 of Sec. 4.3.3: the dissertation's iterative stick-slip method (the reference).

The total friction force is ramped in steps; at each step a Gauss-Seidel sweep
over the beams of the :class:`~singletrack.models.contact.beam_spring.BeamNetwork`
moves every slipping beam along its residual force until the largest move is
below a threshold (lines 7-23).  The convex program of
:func:`~singletrack.models.contact.beam_spring.solve_beam_spring` is compared
against it (see ``bench/contact.py`` and docs/errata.md E36).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from singletrack._validate import in_range, integer, one_of, positive
from singletrack.errors import ConfigError, ModelError
from singletrack.models.contact.beam_spring import BeamNetwork, network_loads
from singletrack.status import SolveStatus

__all__ = ["Algorithm1Options", "Algorithm1Result", "algorithm1", "TARGET_ATOL"]

TARGET_ATOL = 1e-12
"""A load step records a snapshot when ``F >= target - TARGET_ATOL`` (N): the ramp
``F + dF`` lands on a target up to the rounding of the repeated sums."""


@dataclass(frozen=True)
class Algorithm1Options:
    """Options of Algorithm 1.

    Attributes
    ----------
    dF : float
        Load increment |Delta F_f| of line 3, N.
    eta : float
        Updating factor of line 19, in (0, 1). 0.5 is a plain Gauss-Seidel step
        (the diagonal stiffness of an interior beam is 4 k_e = 8 E h).
    E_thresh : float
        Stopping threshold on max ||Delta u|| of line 7, m.
    springs : {"nonlinear", "linear"}
        (4.11) as printed, or its small-displacement (axial) linearisation.
    max_sweeps : int
        Guard on the inner loop of lines 7-23.
    flow : {"printed", "aligned"}
        ``"printed"``: lines 12-19 as printed (a beam flagged A(i) = 0 never
        re-sticks; line 19 moves it along r until |r| = mu f_z, whatever the
        direction of its accumulated slip).  ``"aligned"`` (a diagnostic variant,
        not the dissertation's): the maximum-dissipation slip rule, i.e. the block
        update w_i <- shrink(w_i + r/k_i, mu f_z,i/k_i) with k_i the largest
        eigenvalue of beam i's 2x2 stiffness block and A(i) = [w_i = 0] re-evaluated
        every visit.  That is projected block Gauss-Seidel on the convex problem of
        :func:`~singletrack.models.contact.network.solve_network`, so it
        converges to the same (unique) forces and stick set.  At eta = 0.5 the two
        differ only in the friction direction: r/|r| (printed) vs the trial slip.
    """

    dF: float = 1.0
    eta: float = 0.5
    E_thresh: float = 1e-10
    springs: Literal["nonlinear", "linear"] = "linear"
    max_sweeps: int = 200000
    flow: Literal["printed", "aligned"] = "printed"

    def __post_init__(self):
        object.__setattr__(self, "eta", in_range("Algorithm1Options.eta", self.eta, 0.0, 1.0, closed=(False, False)))
        object.__setattr__(self, "dF", positive("Algorithm1Options.dF", self.dF, unit="N"))
        object.__setattr__(self, "E_thresh", positive("Algorithm1Options.E_thresh", self.E_thresh, unit="m"))
        one_of("Algorithm1Options.springs", self.springs, ("nonlinear", "linear"))
        object.__setattr__(self, "max_sweeps", integer("Algorithm1Options.max_sweeps", self.max_sweeps, minimum=1))
        one_of("Algorithm1Options.flow", self.flow, ("printed", "aligned"))


@dataclass(frozen=True)
class Algorithm1Result:
    """Snapshots of Algorithm 1 at the requested total forces.

    Attributes
    ----------
    Ff : ndarray, shape (K, 2)
        Total friction force of each snapshot, N.
    w : ndarray, shape (K, N, 2)
        Tip displacement u - u_0, m.
    f : ndarray, shape (K, N, 2)
        Friction force f_f, N (sign of (4.9): f_f = -(f_e + f_b + s f_dP)).
    stick : ndarray of bool, shape (K, N)
        A(i) = 1.
    sweeps : ndarray of int, shape (K,)
        Inner sweeps (lines 7-23) spent up to each snapshot.
    statuses : tuple of SolveStatus, length K
        Each snapshot: OPTIMAL (the sweeps converged), FULL_SLIP (every beam slips;
        this and the later snapshots repeat that state) or MAX_ITERATIONS
        (``max_sweeps`` reached; likewise repeated).
    status : SolveStatus
        The run: the last snapshot's status (FULL_SLIP with no snapshot when every
        beam slips from the start).
    message : str
    solve_time_s : float
        Wall time of the whole ramp, s.
    """

    Ff: np.ndarray
    w: np.ndarray
    f: np.ndarray
    stick: np.ndarray
    sweeps: np.ndarray
    statuses: tuple
    status: SolveStatus
    message: str
    solve_time_s: float

    @property
    def success(self) -> bool:
        """``status.success``."""
        return self.status.success


def algorithm1(net: BeamNetwork, targets, direction=(1.0, 0.0), options: Algorithm1Options | None = None,
               initial=None) -> Algorithm1Result:
    """Algorithm 1 of Sec. 4.3.3, the reference iterative method.

    The total force is ramped along ``direction`` in steps ``options.dF`` and the
    state is recorded when it reaches each |F_f| in ``targets`` (N, ascending; the
    last step is shortened to land exactly on a target).

    Faithful to the printed algorithm except where it is inconsistent (see the
    module ERRATA): line 19 is taken with the sign of (4.9),
    f_f = -mu f_z r/||r||, r = f_e + f_b + s f_dP (the printed +sign would break
    sum f_f = F_f); "go to Line 9" on line 16 continues the sweep with the next
    beam.  Spring forces are cached and updated when a beam moves, which gives
    the same sequence of states as recomputing them (line 10).

    ``initial=(w, stick)`` (shapes (N, 2) m and (N,) bool) starts the iteration from
    a given tip displacement and A instead of line 1's w = 0, A = 1; with
    ``dF >= targets[0]`` the first load step lands on the target, so the run tests
    whether that state is a fixed point of lines 7-23 (one sweep, A unchanged).
    """
    opt = options if options is not None else Algorithm1Options()
    t0 = time.perf_counter()
    targets = np.sort(np.atleast_1d(np.asarray(targets, float)))
    if np.any(targets <= 0):
        raise ConfigError(f"targets = {targets!r} N; accepted: all > 0")
    dvec = np.asarray(direction, float)
    dvec = dvec / np.linalg.norm(dvec)
    n = net.n
    ke = net.k_e
    nbr = [[] for _ in range(n)]
    for (i, j), L0 in zip(net.edges, net.rest):
        nbr[i].append((j, L0))
        nbr[j].append((i, L0))
    X0 = net.centers.copy()
    U = X0.copy()  # current positions u^i
    glim = net.mu * net.fz
    A = np.ones(n, bool)
    if initial is not None:
        w_init, a_init = initial
        w_init = np.asarray(w_init, float)
        a_init = np.asarray(a_init, bool)
        if w_init.shape != (n, 2) or a_init.shape != (n,):
            raise ModelError(f"initial=(w, stick) needs shapes ({n}, 2) and ({n},)")
        U = X0 + w_init
        A = a_init.copy()
    lin = opt.springs == "linear"
    E_dir = {}
    for i in range(n):
        for j, L0 in nbr[i]:
            d0 = X0[j] - X0[i]
            E_dir[(i, j)] = d0 / L0

    def fe_of(i):
        acc0 = 0.0
        acc1 = 0.0
        ui0, ui1 = U[i, 0], U[i, 1]
        for j, L0 in nbr[i]:
            d0 = U[j, 0] - ui0
            d1 = U[j, 1] - ui1
            if lin:
                e = E_dir[(i, j)]
                w0 = d0 - (X0[j, 0] - X0[i, 0])
                w1 = d1 - (X0[j, 1] - X0[i, 1])
                pr = e[0] * w0 + e[1] * w1
                acc0 += pr * e[0]
                acc1 += pr * e[1]
            else:
                L = (d0 * d0 + d1 * d1) ** 0.5
                s = 1.0 - L0 / L
                acc0 += d0 * s
                acc1 += d1 * s
        return ke * acc0, ke * acc1

    snaps = []  # (Ff, w, f, A, sweeps, status) of each snapshot

    def record(Fvec, status):
        snaps.append((Fvec, U - X0, f_f.copy(), A.copy(), sweeps, status))

    F = 0.0
    sweeps = 0
    k_target = 0
    f_f = np.zeros((n, 2))
    step_gain = opt.eta / (4.0 * net.E * net.h)
    aligned = opt.flow == "aligned"
    if aligned:
        Kd = net.stiffness()
        dxx, dyy = Kd.diagonal()[:n], Kd.diagonal()[n:]
        dxy = np.asarray(Kd[np.arange(n), np.arange(n) + n]).reshape(-1)
        kbar = 0.5 * (dxx + dyy) + np.sqrt(0.25 * (dxx - dyy) ** 2 + dxy ** 2)
    while k_target < len(targets):
        F = min(F + opt.dF, targets[k_target])  # line 3
        if A.sum() == 0:
            break
        f_b, f_dP, _ = network_loads(net, F * dvec)  # lines 4-5
        load = f_b + f_dP
        err = 1.0
        while err > opt.E_thresh:  # line 7
            err = 0.0
            sweeps += 1
            if sweeps > opt.max_sweeps:
                break
            for i in range(n):  # line 9
                fe0, fe1 = fe_of(i)  # line 10
                r0 = fe0 + load[i, 0]
                r1 = fe1 + load[i, 1]
                rn = (r0 * r0 + r1 * r1) ** 0.5
                if aligned:
                    # w_i <- shrink(w_i + r/k, glim/k): block prox step (maximum dissipation)
                    v0 = U[i, 0] - X0[i, 0] + r0 / kbar[i]
                    v1 = U[i, 1] - X0[i, 1] + r1 / kbar[i]
                    vn = (v0 * v0 + v1 * v1) ** 0.5
                    sc = max(0.0, 1.0 - glim[i] / (kbar[i] * vn)) if vn > 0 else 0.0
                    du0 = X0[i, 0] + sc * v0 - U[i, 0]
                    du1 = X0[i, 1] + sc * v1 - U[i, 1]
                    U[i, 0] += du0
                    U[i, 1] += du1
                    A[i] = sc == 0.0
                    # friction after the move (exact for linear springs and an isotropic block)
                    f_f[i, 0] = -(r0 - kbar[i] * du0)
                    f_f[i, 1] = -(r1 - kbar[i] * du1)
                    err = max(err, (du0 * du0 + du1 * du1) ** 0.5)
                    continue
                if A[i]:
                    if rn < glim[i]:  # line 13
                        f_f[i, 0], f_f[i, 1] = -r0, -r1  # line 14
                        continue
                    A[i] = False  # line 16
                    continue
                # line 19, with the sign of (4.9)
                sc = glim[i] / rn if rn > 0 else 0.0
                f_f[i, 0], f_f[i, 1] = -sc * r0, -sc * r1
                du0 = step_gain * (r0 - sc * r0)
                du1 = step_gain * (r1 - sc * r1)
                U[i, 0] += du0
                U[i, 1] += du1
                err = max(err, (du0 * du0 + du1 * du1) ** 0.5)
            if A.sum() == 0 and not aligned:
                break
        if aligned:
            for i in range(n):  # equilibrium friction (4.9) of the converged state
                fe0, fe1 = fe_of(i)
                f_f[i, 0], f_f[i, 1] = -(fe0 + load[i, 0]), -(fe1 + load[i, 1])
        if sweeps > opt.max_sweeps:
            status = SolveStatus.MAX_ITERATIONS
        elif A.sum() == 0:
            status = SolveStatus.FULL_SLIP
        else:
            status = SolveStatus.OPTIMAL
        if F >= targets[k_target] - TARGET_ATOL:
            record(F * dvec, status)
            k_target += 1
        if status is not SolveStatus.OPTIMAL:
            while k_target < len(targets):
                record(targets[k_target] * dvec, status)
                k_target += 1
    wall = time.perf_counter() - t0
    if not snaps:
        return Algorithm1Result(np.zeros((0, 2)), np.zeros((0, n, 2)), np.zeros((0, n, 2)), np.zeros((0, n), bool),
                                np.zeros(0, int), (), SolveStatus.FULL_SLIP,
                                "every beam slips from the start (A = 0): no snapshot", wall)
    cols = list(zip(*snaps))
    status = cols[5][-1]
    message = {SolveStatus.OPTIMAL: f"{len(snaps)} snapshots, sweeps converged to E_thresh = {opt.E_thresh:g} m",
               SolveStatus.FULL_SLIP: "every beam slips: full slip reached on the ramp",
               SolveStatus.MAX_ITERATIONS: f"max_sweeps = {opt.max_sweeps} reached"}[status]
    return Algorithm1Result(np.array(cols[0]), np.array(cols[1]), np.array(cols[2]), np.array(cols[3]),
                            np.array(cols[4]), tuple(cols[5]), status, message, wall)


