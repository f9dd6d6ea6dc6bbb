"""Symbolic equations of motion of nonholonomic systems, in CasADi.

Two independent derivations are provided:

* `bloch_equations`: the constrained Lagrangian method of Bloch [72], the
  dissertation's (2.13)-(2.14).  Generalized coordinates are split into base
  ``r`` (dimension n) and fiber ``s`` (dimension k) with the constraint
  ``sdot + A(r, s) rdot = 0`` (2.5).  With the constrained Lagrangian
  ``L_c(r, rdot, s) = L(r, rdot, s, -A rdot)`` the equations are

  .. math::
      \\frac{d}{dt}\\frac{\\partial L_c}{\\partial \\dot r^i}
      - \\frac{\\partial L_c}{\\partial r^i}
      + A^k_i \\frac{\\partial L_c}{\\partial s^k}
      = -\\frac{\\partial L}{\\partial \\dot s^l} C^l_{ij} \\dot r^j + \\tau_i ,

  with the curvature (2.14)
  ``C^l_ij = dA^l_i/dr^j - dA^l_j/dr^i + A^k_i dA^l_j/ds^k - A^k_j dA^l_i/ds^k``.

* `multiplier_equations`: the classical Lagrange-multiplier form on all
  coordinates ``q = (r, s)`` with Pfaffian constraints ``W(q) qdot = 0``,
  ``M qddot + h = Q + W^T lambda``, ``W qddot + Wdot qdot = 0``.

The two agree on admissible motions, which the tests check; the motorcycle
model is built from the first and verified against the second.

Generalized forces are obtained from virtual power, never read off a matrix:
if the power of the applied forces is ``P(q, qdot)`` (linear in qdot), then
``Q = dP/dqdot`` (`generalized_forces`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from singletrack.errors import ModelError

__all__ = [
    "NonholonomicSystem",
    "constrained_lagrangian",
    "curvature",
    "total_time_derivative",
    "bloch_equations",
    "multiplier_equations",
    "generalized_forces",
    "linear_form",
]


@dataclass(frozen=True)
class NonholonomicSystem:
    """Base/fiber description of a nonholonomic mechanical system.

    Attributes
    ----------
    r, rdot, rddot : casadi.SX, shape (n, 1)
        Base coordinates, velocities and accelerations (pure symbols).
    s, sdot : casadi.SX, shape (k, 1)
        Fiber coordinates and velocities (pure symbols).
    A : casadi.SX, shape (k, n)
        Connection: ``sdot = -A(r, s) rdot`` (2.5).
    lagrangian : casadi.SX, scalar
        ``L(r, rdot, s, sdot)`` (2.9)-(2.10), unconstrained.
    """

    r: ca.SX
    rdot: ca.SX
    rddot: ca.SX
    s: ca.SX
    sdot: ca.SX
    A: ca.SX
    lagrangian: ca.SX

    def __post_init__(self) -> None:
        n, k = self.r.numel(), self.s.numel()
        for name, v, size in (("rdot", self.rdot, n), ("rddot", self.rddot, n), ("sdot", self.sdot, k)):
            if v.numel() != size or not v.is_valid_input():
                raise ModelError(f"NonholonomicSystem.{name} must be {size} pure symbols, got shape {v.shape}")
        if self.A.shape != (k, n):
            raise ModelError(f"NonholonomicSystem.A has shape {self.A.shape}, expected ({k}, {n})")
        if self.lagrangian.numel() != 1:
            raise ModelError("NonholonomicSystem.lagrangian must be scalar")

    @property
    def constrained_sdot(self) -> ca.SX:
        """Fiber velocities on the constraint, ``-A rdot``, shape (k, 1)."""
        return -ca.mtimes(self.A, self.rdot)

    def constrain(self, expr: ca.SX) -> ca.SX:
        """Substitute ``sdot = -A rdot`` into an expression."""
        return ca.substitute(expr, self.sdot, self.constrained_sdot)


def constrained_lagrangian(system: NonholonomicSystem) -> ca.SX:
    """The constrained Lagrangian ``L_c = L(r, rdot, s, -A rdot)`` (2.11)."""
    return system.constrain(system.lagrangian)


def curvature(system: NonholonomicSystem) -> list[ca.SX]:
    """Curvature of the connection (2.14), one (n, n) matrix per fiber coordinate.

    Returns
    -------
    list of casadi.SX, length k, each shape (n, n)
        ``C[l][i, j] = C^l_ij``.
    """
    A, r, s = system.A, system.r, system.s
    k = s.numel()
    out = []
    for l in range(k):
        dAl_dr = ca.jacobian(A[l, :].T, r)  # [i, j] = dA^l_i / dr^j
        C = dAl_dr - dAl_dr.T
        for kk in range(k):
            dAl_dsk = ca.jacobian(A[l, :].T, s[kk])  # (n, 1): dA^l_i / ds^k
            Ak = A[kk, :].T  # (n, 1): A^k_i
            C = C + ca.mtimes(Ak, dAl_dsk.T) - ca.mtimes(dAl_dsk, Ak.T)
        out.append(C)
    return out


def total_time_derivative(expr: ca.SX, system: NonholonomicSystem) -> ca.SX:
    """``d/dt`` of ``expr(r, rdot, s)`` along admissible motions (``sdot = -A rdot``)."""
    d = ca.jtimes(expr, system.r, system.rdot) + ca.jtimes(expr, system.rdot, system.rddot)
    d = d + ca.jtimes(expr, system.s, system.constrained_sdot)
    if ca.depends_on(expr, system.sdot):
        raise ModelError("total_time_derivative: expression still depends on sdot; constrain it first")
    return d


def bloch_equations(system: NonholonomicSystem, tau: ca.SX) -> ca.SX:
    """Residual of the constrained Lagrange equations (2.13), shape (n, 1).

    Parameters
    ----------
    system : NonholonomicSystem
    tau : casadi.SX, shape (n, 1)
        Generalized forces on the base coordinates, already reduced to the
        constraint (``tau_i = Q_r,i - A^k_i Q_s,k``; see `generalized_forces`).

    Returns
    -------
    casadi.SX, shape (n, 1)
        ``E(r, rdot, rddot, s)``; the equations of motion are ``E = 0``.
    """
    L_c = constrained_lagrangian(system)
    dLc_drdot = ca.gradient(L_c, system.rdot)
    dLc_dr = ca.gradient(L_c, system.r)
    dLc_ds = ca.gradient(L_c, system.s)
    A = system.A
    E = total_time_derivative(dLc_drdot, system) - dLc_dr + ca.mtimes(A.T, dLc_ds)
    p = system.constrain(ca.gradient(system.lagrangian, system.sdot))  # momentum dL/dsdot on the constraint
    for l, C in enumerate(curvature(system)):
        E = E + p[l] * ca.mtimes(C, system.rdot)
    return E - tau


def multiplier_equations(
    lagrangian: ca.SX,
    q: ca.SX,
    qdot: ca.SX,
    qddot: ca.SX,
    W: ca.SX,
    Q: ca.SX,
) -> tuple[ca.SX, ca.SX]:
    """Lagrange-multiplier equations of motion, as an augmented linear system.

    Parameters
    ----------
    lagrangian : casadi.SX, scalar, in ``q, qdot``
    q, qdot, qddot : casadi.SX, shape (N, 1)
    W : casadi.SX, shape (c, N)
        Pfaffian constraints ``W(q) qdot = 0``.
    Q : casadi.SX, shape (N, 1)
        Generalized applied forces.

    Returns
    -------
    K : casadi.SX, shape (N + c, N + c)
        ``[[M, -W^T], [W, 0]]``.
    b : casadi.SX, shape (N + c, 1)
        Right-hand side; ``K [qddot; lambda] = b``.
    """
    p = ca.gradient(lagrangian, qdot)
    M = ca.jacobian(p, qdot)
    dp_dt_no_acc = ca.jtimes(p, q, qdot)
    h = dp_dt_no_acc - ca.gradient(lagrangian, q)
    Wdot_qdot = ca.jtimes(ca.mtimes(W, qdot), q, qdot)
    c = W.shape[0]
    K = ca.blockcat([[M, -W.T], [W, ca.SX.zeros(c, c)]])
    b = ca.vertcat(Q - h, -Wdot_qdot)
    if ca.depends_on(b, qddot):
        raise ModelError("multiplier_equations: right-hand side depends on qddot")
    return K, b


def generalized_forces(power: ca.SX, velocities: ca.SX) -> ca.SX:
    """Generalized forces from virtual power, ``Q = dP/dqdot``, shape (n, 1).

    ``power`` must be linear in ``velocities`` (forces themselves independent
    of the velocities being varied; pass them as symbols and substitute later).
    """
    Q = ca.gradient(power, velocities)
    if ca.depends_on(Q, velocities):
        raise ModelError("generalized_forces: power is not linear in the velocities")
    return Q


def linear_form(expr: ca.SX, variables: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Split an expression affine in ``variables``: ``expr = J variables + b``.

    Raises `ModelError` if ``expr`` is not affine in ``variables``.

    Returns
    -------
    J : casadi.SX, shape (m, n)
    b : casadi.SX, shape (m, 1)
    """
    J = ca.jacobian(expr, variables)
    if ca.depends_on(J, variables):
        raise ModelError("linear_form: expression is not affine in the given variables")
    b = ca.substitute(expr, variables, ca.SX.zeros(variables.shape))
    return J, b
