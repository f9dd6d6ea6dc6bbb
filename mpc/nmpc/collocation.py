"""Radau IIA collocation steps with their sensitivities for the NMPC's QP data (issue 16).

The lateral tire mode of the Ch.2 motorcycle is stiff at low speed (eigenvalue about
``-730/v_rx`` 1/s: -146 at 5 m/s), and explicit RK4 is stable only for ``|lambda| h < 2.78``; so
the NMPC integrates each interval ``dt = 0.05 s`` with 4 RK4 substeps (`NMPCOptions.substeps`),
16 model evaluations with their Jacobians per stage.  Radau IIA with ``s`` stages (order ``2s - 1``,
L-stable: stable for every ``Re(lambda) < 0`` at any step) needs fewer.

One step of length ``h`` from ``x`` with control ``u`` held (Hairer & Wanner, *Solving ODEs II*,
§IV.5): the stage derivatives ``K = (K_1..K_s)`` solve

    R_i(K) = K_i - f(x + h sum_j a_ij K_j, u) = 0,   i = 1..s,

and ``x_next = x + h sum_i b_i K_i`` (``b`` the last row of ``a``: stiffly accurate).  The
equations are solved by a FIXED number of Newton iterations, so the map is an explicit SX
expression (expandable, code-generated like RK4):

* predictor: one linearly implicit step from ``K = 0`` with the Jacobian at ``x`` on every stage,
  ``(I - h a (x) J(x)) K = 1 (x) f(x)`` (exact for linear dynamics);
* ``newton`` full Newton iterations ``K <- K - M(K)^-1 R(K)``, ``M_ij = delta_ij I - h a_ij J(Z_i)``,
  ``J(Z_i) = df/dx`` at the stage point ``Z_i = x + h sum_j a_ij K_j``.

The sensitivities come by the implicit function theorem from the last iteration's matrix:
``dK/dx = M^-1 (1 (x) J_i)``, ``dK/du = M^-1 [df/du (Z_i)]_i``, solved with the Newton update
in one factorization (right-hand sides ``[R, J, B]``), then ``dx_next/dx = I + h sum_i b_i dK_i/dx``,
``dx_next/du = h sum_i b_i dK_i/du``.  They equal the exact derivative of the truncated map up to
terms proportional to the last Newton residual (quadratically small); the map itself (the gap of
the QP, and the NLP's dynamics) is the truncated one, the same arithmetic in both functions.

Costs per step: ``1 + s * newton`` model evaluations with Jacobians (against 4 per RK4 substep)
and ``newton + 1`` solves of order ``s nx`` (`sparse_lu_solve`: elimination on the structural
nonzeros, written out in SX).

Measured (issue 16, the motorcycle with smooth tires, 20 states of recorded eight-tracking plans,
bench/nmpc.py ``discretization_errors`` and the mapped 40-stage sensitivities compiled -O3):
2 steps, 2 stages, 1 Newton iteration: largest one-interval error against RK4 with 64 substeps
2.6e-4 rad/s in the roll rate (4 RK4 substeps 3.1e-4), 0.60 ms against RK4's 1.82 ms; 1 step of
2 stages 5.8e-3, 1 step of 3 stages 2.1e-3 (not equal accuracy); more Newton iterations change
the errors by less than their second digit.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["radau_tableau", "radau_functions", "sparse_lu_solve"]


def radau_tableau(stages: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Butcher tableau ``(c, a, b)`` of the ``stages``-stage Radau IIA method (order ``2 stages - 1``).

    ``c`` the Radau points on (0, 1] (``c_s = 1``), ``a_ij = int_0^{c_i} l_j``, ``b_j = int_0^1 l_j``
    with ``l_j`` the Lagrange basis on ``c``; shapes (s,), (s, s), (s,).
    """
    c = np.array(ca.collocation_points(int(stages), "radau"), dtype=float)
    s = c.size
    a, b = np.zeros((s, s)), np.zeros(s)
    for j in range(s):
        poly = np.poly1d([1.0])
        for m in range(s):
            if m != j:
                poly *= np.poly1d([1.0, -c[m]]) / (c[j] - c[m])
        ip = np.polyint(poly)
        a[:, j] = ip(c) - ip(0.0)
        b[j] = ip(1.0) - ip(0.0)
    return c, a, b


def sparse_lu_solve(M: ca.SX, B: ca.SX) -> ca.SX:
    """``M^-1 B`` by Gaussian elimination without pivoting on the structural nonzeros (SX).

    casadi's SX ``solve`` factors densely (QR): 14.7 k operations for the 16 x 16 Newton matrix of
    2-stage Radau on the motorcycle with 12 right-hand sides, against 3.6 k here (``M`` has 106 of
    256 entries nonzero).  No pivoting: ``M = I - h (a_ij J_i)`` is the identity plus a small
    perturbation for the non-stiff modes, and its stiff modes (eigenvalues of ``J`` with
    ``Re < 0``) make the diagonal larger; a zero or tiny pivot (only if ``h a_ii J_kk`` is
    near 1) gives a non-finite or huge step, which the RTI flags as a failed step.
    """
    n, m = M.size1(), B.size2()
    A = [[M[i, j] for j in range(n)] for i in range(n)]
    R = [[B[i, j] for j in range(m)] for i in range(n)]
    nz = lambda e: not e.is_zero()  # noqa: E731  (structural or constant zero: no operation)
    for k in range(n):
        piv = A[k][k]
        for i in range(k + 1, n):
            if not nz(A[i][k]):
                continue
            lik = A[i][k] / piv
            for j in range(k + 1, n):
                if nz(A[k][j]):
                    A[i][j] = A[i][j] - lik * A[k][j]
            for j in range(m):
                if nz(R[k][j]):
                    R[i][j] = R[i][j] - lik * R[k][j]
    X = [[None] * m for _ in range(n)]
    for i in range(n - 1, -1, -1):
        for j in range(m):
            acc = R[i][j]
            for k in range(i + 1, n):
                if nz(A[i][k]) and nz(X[k][j]):
                    acc = acc - A[i][k] * X[k][j]
            X[i][j] = acc / A[i][i]
    return ca.vertcat(*[ca.horzcat(*row) for row in X])


def radau_functions(f: ca.Function, p, h: float, steps: int, stages: int = 2, newton: int = 1,
                    guess: str = "linear", name: str = "radau") -> tuple[ca.Function, ca.Function]:
    """One interval of Radau IIA (module docstring): the map and the map with its Jacobians.

    Parameters
    ----------
    f : casadi.Function
        ``f(x, u, p) -> xdot`` (SX-expandable), shapes (n_x,1), (n_u,1), (n_p,1) -> (n_x,1).
    p : array_like, shape (n_p,), or None
        Numeric model parameters (folded in); None: a third input ``p`` of both functions.
    h : float
        Interval length, s.
    steps : int
        Radau steps of ``h / steps`` each.
    stages : int
        Collocation stages s (order 2s - 1).
    newton : int
        Full Newton iterations after the first guess (>= 0; >= 1 with ``guess="explicit"``).
    guess : {"linear", "explicit"}
        First guess of ``K``: the linearly implicit predictor (one more solve), or ``K_i = f(x, u)``.
    name : str

    Returns
    -------
    step : casadi.Function
        SX ``(x, u[, p]) -> x_next`` (n_x,1).
    step_jacobian : casadi.Function
        SX ``(x, u[, p]) -> (x_next, dx_next/dx, dx_next/du)``, shapes (n_x,1), (n_x,n_x), (n_x,n_u);
        ``x_next`` the same expression as ``step``'s.
    """
    nx, nu = f.size1_in(0), f.size1_in(1)
    s = int(stages)
    _c, a, b = radau_tableau(s)
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    runtime = p is None
    ps = ca.SX.sym("p", f.size1_in(2)) if runtime else ca.DM(np.asarray(p, dtype=float))
    xv, uv, pv = ca.SX.sym("xv", nx), ca.SX.sym("uv", nu), ca.SX.sym("pv", f.size1_in(2))
    fv = f(xv, uv, pv)
    fj = ca.Function(f"{name}_fj", [xv, uv, pv], [fv, ca.jacobian(fv, xv), ca.jacobian(fv, uv)], {"cse": True})
    hs = h / int(steps)
    I = ca.SX.eye(nx)
    xk, Sx, Su = x, None, None
    for _ in range(int(steps)):
        f0, J0, B0 = fj(xk, u, ps)
        if guess == "linear":  # predictor: (I - hs a (x) J0) K = 1 (x) f0
            M = ca.SX.eye(s * nx) - hs * ca.kron(ca.DM(a), J0)
            K = sparse_lu_solve(M, ca.repmat(f0, s, 1))
        else:
            M, K = None, ca.repmat(f0, s, 1)
        Js, Bs, R = [J0] * s, [B0] * s, None
        for _it in range(int(newton)):
            Kb = [K[i * nx:(i + 1) * nx] for i in range(s)]
            ev = [fj(xk + hs * sum(float(a[i, j]) * Kb[j] for j in range(s)), u, ps) for i in range(s)]
            R = ca.vertcat(*[Kb[i] - ev[i][0] for i in range(s)])
            Js, Bs = [e[1] for e in ev], [e[2] for e in ev]
            M = ca.SX.eye(s * nx) - hs * ca.blockcat([[float(a[i, j]) * Js[i] for j in range(s)] for i in range(s)])
            if _it < newton - 1:
                K = K - sparse_lu_solve(M, R)
        # the last iteration's update and the sensitivities from one factorization of M
        rhs = ca.horzcat(ca.vertcat(*Js), ca.vertcat(*Bs))
        if R is not None:
            rhs = ca.horzcat(R, rhs)
        sol = sparse_lu_solve(M, rhs)
        if R is not None:
            K, sol = K - sol[:, 0], sol[:, 1:]
        dKx, dKu = sol[:, :nx], sol[:, nx:]
        wb = [hs * float(b[i]) for i in range(s)]
        xk = xk + sum(wb[i] * K[i * nx:(i + 1) * nx] for i in range(s))
        Ax = I + sum(wb[i] * dKx[i * nx:(i + 1) * nx, :] for i in range(s))
        Au = sum(wb[i] * dKu[i * nx:(i + 1) * nx, :] for i in range(s))
        # chain: x_k depends on (x, u) through the earlier steps
        Sx, Su = (Ax, Au) if Sx is None else (ca.mtimes(Ax, Sx), ca.mtimes(Ax, Su) + Au)
    ins, names = ([x, u, ps], ["x", "u", "p"]) if runtime else ([x, u], ["x", "u"])
    step = ca.Function(name, ins, [xk], names, ["x_next"])
    jac = ca.Function(f"{name}_sens", ins, [xk, Sx, Su], names, ["x_next", "A", "B"], {"cse": True})
    return step, jac
