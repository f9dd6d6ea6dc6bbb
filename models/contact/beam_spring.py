"""Beam-spring network tire model of Sec. 4.3: geometry, stiffness, loads, and its solve.

The contact patch is cut into N square beams (side c, height 2h) on a c x c grid
inside the ellipse x^2/L_x^2 + y^2/L_y^2 <= 1.  Neighbouring beams (8-neighbour
topology) are joined by springs k_e = 2 E h (4.10) with the geometric law (4.11);
each beam carries a bending force f_b = k_b delta (4.12)-(4.13), k_b = 3EI/(2h)^3,
I = c^4/12; boundary beams carry the side-wall force (4.16)-(4.19).

Two loading interpretations of f_b (``bending``):

- ``"load"`` (Algorithm 1): f_b is a prescribed load from (4.12) at the current
  total force; equilibrium (4.9) then gives ``sum f_f = F_f`` exactly.
- ``"spring"``: (4.12) prescribes the deflection of the beam *base*; the bending
  force is ``k_b (delta - w)`` with w the tip slip (adds k_b to the stiffness).
  This is the brush-model reading; with k_e = 0 it reduces to the brush
  ``f = clip(-k_b delta, +-mu fz)``.

``w`` is the tip displacement on the road (zero in stick), in m.
:func:`solve_beam_spring` solves the network as the convex program of
:func:`~singletrack.models.contact.network.solve_network`; :func:`network_kkt`
checks any state against its KKT conditions.  The dissertation's iterative
Algorithm 1 is in :mod:`~singletrack.models.contact.algorithm1`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.integrate as si
import scipy.sparse as sp

from singletrack._validate import in_range, one_of, positive
from singletrack.errors import ModelError
from singletrack.models.contact.backends import DEFAULT_TOL
from singletrack.models.contact.friction_sets import check_loads
from singletrack.models.contact.network import NetworkSolution, solve_network

__all__ = [
    "BeamNetwork",
    "beam_network",
    "network_loads",
    "solve_beam_spring",
    "tip_deflection",
    "boundary_integral",
    "NetworkKKT",
    "network_kkt",
]


@dataclass(frozen=True)
class BeamNetwork:
    """Geometry and stiffness of the beam-spring network.

    Attributes
    ----------
    centers : ndarray, shape (N, 2)
        Beam centres (x toward the leading edge, y lateral), m.
    boundary : ndarray of bool, shape (N,)
        True for beams on dP (at least one of the 8 neighbours outside P).
    edges : ndarray of int, shape (M, 2)
        Spring end beams (i < j).
    rest : ndarray, shape (M,)
        Rest lengths |u_j0 - u_i0| (c or sqrt(2) c), m.
    pn : ndarray, shape (N,)
        Normal pressure at each beam, Pa.
    fz : ndarray, shape (N,)
        Normal force of each beam, f_z^i = P_n^i c^2, N.
    c, h, E, G, nu, mu, Lx, Ly, H, R_c : float
        Grid size, half thickness, moduli, Poisson ratio, friction, patch radii,
        rotation-axis distances of (4.16) for x (H) and y (R_c - (R_o - H)), SI.
    k_e, k_b : float
        Spring (4.10) and bending (4.13) stiffness, N/m.
    """

    centers: np.ndarray
    boundary: np.ndarray
    edges: np.ndarray
    rest: np.ndarray
    pn: np.ndarray
    fz: np.ndarray
    c: float
    h: float
    E: float
    G: float
    nu: float
    mu: float
    Lx: float
    Ly: float
    H: float
    H_y: float
    k_e: float
    k_b: float
    K_x: float = field(default=np.nan)
    K_y: float = field(default=np.nan)

    @property
    def n(self) -> int:
        return len(self.centers)

    def stiffness(self, bending: Literal["load", "spring"] = "load", k_e: float | None = None) -> sp.csc_matrix:
        """Linearised stiffness of (4.10)-(4.11), shape (2N, 2N), ordering [x.., y..], N/m.

        Small-displacement limit of (4.11): each spring is axial,
        f_e^{ij} = k_e e e^T (w_j - w_i) with e the unit rest direction.
        """
        ke = self.k_e if k_e is None else float(k_e)
        n = self.n
        i, j = self.edges[:, 0], self.edges[:, 1]
        d = self.centers[j] - self.centers[i]
        e = d / np.linalg.norm(d, axis=1)[:, None]
        rows, cols, vals = [], [], []
        for a in range(2):
            for b in range(2):
                kab = ke * e[:, a] * e[:, b]
                ia, ib = i + a * n, i + b * n
                ja, jb = j + a * n, j + b * n
                rows += [ia, ja, ia, ja]
                cols += [ib, jb, jb, ib]
                vals += [kab, kab, -kab, -kab]
        K = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(2 * n, 2 * n))
        if bending == "spring":
            K = K + self.k_b * sp.eye(2 * n, format="csc")
        return K.tocsc()


def boundary_integral(L_major: float, L_minor: float, H: float) -> float:
    """K_x of (4.18): int_0^{Lx} sqrt(H^2 + x^2) sqrt(1 + Ly^2 x^2/(Lx^2 (Lx^2 - x^2))) dx, m^2.

    The integrable 1/sqrt endpoint singularity is removed by x = Lx sin t.
    """
    def integrand(t):
        x = L_major * np.sin(t)
        # ds = sqrt(dx^2 + dy^2) with x = Lx sin t, y = Ly cos t
        ds = np.sqrt((L_major * np.cos(t)) ** 2 + (L_minor * np.sin(t)) ** 2)
        return np.sqrt(H * H + x * x) * ds

    return float(si.quad(integrand, 0.0, np.pi / 2, epsabs=0, epsrel=1e-12)[0])


def beam_network(
    Lx: float,
    Ly: float,
    pressure,
    params=None,
    Fz: float | None = None,
    R_c: float | None = None,
) -> BeamNetwork:
    """Build the network on a c x c grid inside the elliptic patch.

    Parameters
    ----------
    Lx, Ly : float
        Patch radii (4.1), m.
    pressure : callable (x, y) -> Pa, or ndarray (N,)
        Normal pressure P_n at the beam centres.
    params : BeamSpringParams, optional
        Table 4.2 (default ``load_params("beam_spring")``).
    Fz : float, optional
        If given, the beam forces are rescaled so that sum f_z = Fz exactly (N).
    R_c : float, optional
        Cross-section radius (for the y boundary force axis); default from the
        geometry of Sec. 4.2.1.

    Notes
    -----
    Beam centres sit at ``(i c, j c)`` (a centred grid, symmetric in x and y).
    """
    from singletrack.models.params import load_params

    p = params if params is not None else load_params("beam_spring")
    c, h = p.c, p.h
    in_range("Lx", Lx, 0.0, p.R_o, unit="m", closed=(False, False))  # a patch inside the tread radius R_o
    positive("Ly", Ly, unit="m")
    if Fz is not None:
        Fz = positive("Fz", Fz, unit="N")  # a total normal load: the tire presses on the road
    nx, ny = int(np.ceil(Lx / c)) + 1, int(np.ceil(Ly / c)) + 1
    I, J = np.meshgrid(np.arange(-nx, nx + 1), np.arange(-ny, ny + 1), indexing="ij")
    inside = (I * c / Lx) ** 2 + (J * c / Ly) ** 2 <= 1.0
    idx = -np.ones(I.shape, int)
    idx[inside] = np.arange(inside.sum())
    # order: x slowest then y -> i increases from trailing (x<0) to leading edge
    centers = np.column_stack([I[inside] * c, J[inside] * c]).astype(float)
    edges = []
    boundary = np.zeros(len(centers), bool)
    off = [(1, 0), (0, 1), (1, 1), (1, -1), (-1, 0), (0, -1), (-1, -1), (-1, 1)]
    for a, b in zip(*np.nonzero(inside)):
        k = idx[a, b]
        for da, db in off:
            aa, bb = a + da, b + db
            if 0 <= aa < I.shape[0] and 0 <= bb < I.shape[1] and inside[aa, bb]:
                if idx[aa, bb] > k:
                    edges.append((k, idx[aa, bb]))
            else:
                boundary[k] = True
    edges = np.array(edges, int)
    rest = np.linalg.norm(centers[edges[:, 1]] - centers[edges[:, 0]], axis=1)
    pn = np.asarray(pressure(centers[:, 0], centers[:, 1]) if callable(pressure) else pressure, float)
    if pn.shape != (len(centers),):
        raise ModelError(f"pressure gives shape {pn.shape}; expected ({len(centers)},)")
    check_loads("pressure", pn, unit="Pa")
    fz = pn * c * c
    if Fz is not None:
        if not fz.sum() > 0:
            raise ModelError(f"pressure is zero at all {len(centers)} beam centres; Fz = {Fz!r} N cannot be "
                             f"distributed; accepted: a pressure > 0 somewhere in the patch")
        fz = fz * (Fz / fz.sum())
        pn = fz / (c * c)
    H = float(np.sqrt(p.R_o ** 2 - Lx ** 2))
    d = p.R_o - H
    Rc = R_c if R_c is not None else (d * d + Ly * Ly) / (2 * d)
    H_y = Rc - d
    I_b = c ** 4 / 12.0
    return BeamNetwork(centers=centers, boundary=boundary, edges=edges, rest=rest, pn=pn, fz=fz, c=c, h=h,
                       E=p.E, G=p.G, nu=p.nu, mu=p.mu, Lx=Lx, Ly=Ly, H=H, H_y=H_y,
                       k_e=2.0 * p.E * h, k_b=3.0 * p.E * I_b / (2 * h) ** 3,
                       K_x=boundary_integral(Lx, Ly, H), K_y=boundary_integral(Ly, Lx, H_y))


def tip_deflection(net: BeamNetwork, Ff) -> np.ndarray:
    """delta^i of (4.12), shape (N, 2), m.  psi_k = F_fk/(mu F_z) is clipped to [-1, 1]."""
    Ff = np.asarray(Ff, float).reshape(2)
    Fz = net.fz.sum()
    psi = np.clip(Ff / (net.mu * Fz), -1.0, 1.0)
    L = np.array([net.Lx, net.Ly])
    mag = 3 * net.mu * Fz / (16 * L) * (2 - net.nu) / net.G * np.sign(psi) * (1 - (1 - np.abs(psi)) ** (2 / 3))
    ratio = net.pn / net.pn.mean()
    return ratio[:, None] * mag[None, :]


def network_loads(net: BeamNetwork, Ff, bending_sign: Literal["printed", "restoring"] = "printed"
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Loads of Algorithm 1 lines 4-5 for a total friction force F_f (N).

    ``bending_sign="printed"``: f_b = +k_b delta (4.13) with delta along F_f (4.12);
    the stick interior then carries friction -f_b, opposite F_f.
    ``"restoring"``: f_b = -k_b delta, the beam's restoring force opposing the
    friction it balances; every beam then carries friction along F_f (the sign
    of Fig. 4.16(c)).  Both satisfy sum f_f = F_f through (4.14).

    Returns
    -------
    f_b : (N, 2) bending forces (4.13), N
    f_dP : (N, 2) boundary forces (4.19), N, zero on interior beams
    delta : (N, 2) tip deflections (4.12), m

    Notes
    -----
    (4.19) is a force per unit boundary length.  On the discrete boundary the
    weights sqrt(H^2 + x_i^2) are normalised over the boundary beams so that
    ``sum f_dP = F_dP = -F_f - F_b`` (4.14) holds exactly.
    """
    Ff = np.asarray(Ff, float).reshape(2)
    one_of("bending_sign", bending_sign, ("printed", "restoring"))
    delta = tip_deflection(net, Ff)
    f_b = net.k_b * delta * (1.0 if bending_sign == "printed" else -1.0)
    F_dP = -Ff - f_b.sum(axis=0)
    b = net.boundary
    wx = np.sqrt(net.H ** 2 + net.centers[b, 0] ** 2)
    wy = np.sqrt(net.H_y ** 2 + net.centers[b, 1] ** 2)
    f_dP = np.zeros_like(f_b)
    f_dP[b, 0] = wx / wx.sum() * F_dP[0]
    f_dP[b, 1] = wy / wy.sum() * F_dP[1]
    return f_b, f_dP, delta


def solve_beam_spring(
    net: BeamNetwork,
    Ff,
    bending: Literal["load", "spring"] = "load",
    method: Literal["qp", "socp"] = "socp",
    cone: Literal["box", "pyramid", "disc"] = "disc",
    n_facets: int = 16,
    solver: str = "osqp",
    tol: float = DEFAULT_TOL,
    k_e: float | None = None,
    bending_sign: Literal["printed", "restoring"] = "printed",
    polish: bool = True,
) -> NetworkSolution:
    """Stick-slip state of the network at total friction force F_f (N), shape (2,).

    Solves the convex program of :func:`solve_network` with the loads of
    (4.12)-(4.19).  ``f`` is the friction force f_f of (4.9).  Default: the exact
    disc (SOCP, Clarabel called directly; ``solver="cvxpy"`` goes through cvxpy),
    refined and certified by the KKT Newton polish (``polish``, see
    :func:`solve_network`); ``method="qp"`` with ``cone="box"|"pyramid"`` uses
    qpsolvers (OSQP) on the polygonal law.
    """
    f_b, f_dP, delta = network_loads(net, Ff, bending_sign)
    g = f_b + f_dP  # "spring": f_b is k_b x the base offset, the same load with k_b added to K
    one_of("bending", bending, ("load", "spring"))
    return solve_network(net.stiffness(bending, k_e=k_e), g, net.fz, net.mu, method=method, cone=cone,
                         solver=solver, n_facets=n_facets, tol=tol, polish=polish)


@dataclass(frozen=True)
class NetworkKKT:
    """KKT (stick/slip complementarity) diagnostics of a network state, see :func:`network_kkt`.

    Attributes
    ----------
    equilibrium : float
        max_i |f_i - (K w - g)_i|, N: the force balance (4.9) with linear springs.
    coulomb_excess : float
        max_i (|f_i| - mu f_z,i), N (<= 0 when the Coulomb limits hold).
    stick_slip : float
        max |w_i| over the beams flagged stick, m (0 for an exact stick).
    slip_saturation : float
        max | |f_i| - mu f_z,i | over the slipping beams, N.
    misalignment : ndarray, shape (N,)
        Angle between the slip w_i and the friction -f_i, rad (NaN on stick beams);
        maximum dissipation requires 0.
    energy : float
        J(w) = 1/2 w'Kw - g'w + sum mu f_z,i |w_i|, J: the objective minimised by the SOCP.
    ratio : ndarray, shape (N,)
        |f_i|/(mu f_z,i).
    """

    equilibrium: float
    coulomb_excess: float
    stick_slip: float
    slip_saturation: float
    misalignment: np.ndarray
    energy: float
    ratio: np.ndarray


def network_kkt(net: BeamNetwork, Ff, w, f, stick, bending_sign: Literal["printed", "restoring"] = "printed"
                ) -> NetworkKKT:
    """KKT conditions of the linearised network problem at a state (w, f, stick).

    The state minimises ``J(w) = 1/2 w'Kw - g'w + sum mu f_z,i |w_i|`` (the disc
    SOCP of :func:`solve_beam_spring`, ``bending="load"``) iff
    ``f = K w - g`` (equilibrium (4.9)), and on every beam either ``w_i = 0`` and
    ``|f_i| <= mu f_z,i`` (stick) or ``f_i = -mu f_z,i w_i/|w_i|`` (slip: saturated
    *and* opposed to the slip, the maximum-dissipation rule).  J is strictly
    convex in the forces, so a state satisfying all of them has the unique forces.

    Parameters
    ----------
    net : BeamNetwork
    Ff : array, shape (2,)
        Total friction force, N.
    w : array, shape (N, 2)
        Tip displacement, m.
    f : array, shape (N, 2)
        Friction forces, N.
    stick : array of bool, shape (N,)
    bending_sign : {"printed", "restoring"}
        As in :func:`network_loads`.
    """
    w = np.asarray(w, float)
    f = np.asarray(f, float)
    stick = np.asarray(stick, bool)
    f_b, f_dP, _ = network_loads(net, Ff, bending_sign)
    g = f_b + f_dP
    n = net.n
    K = net.stiffness()
    wv = np.concatenate([w[:, 0], w[:, 1]])
    kw = K @ wv
    res = np.column_stack([kw[:n], kw[n:]]) - g
    glim = net.mu * net.fz
    fn = np.linalg.norm(f, axis=1)
    wn = np.linalg.norm(w, axis=1)
    slip = ~stick
    cosang = np.full(n, np.nan)
    ok = slip & (wn > 0) & (fn > 0)
    cosang[ok] = np.clip(-(f[ok] * w[ok]).sum(1) / (fn[ok] * wn[ok]), -1.0, 1.0)
    energy = 0.5 * wv @ kw - (g[:, 0] @ w[:, 0] + g[:, 1] @ w[:, 1]) + glim @ wn
    return NetworkKKT(equilibrium=float(np.abs(f - res).max()),
                      coulomb_excess=float((fn - glim).max()),
                      stick_slip=float(wn[stick].max()) if stick.any() else 0.0,
                      slip_saturation=float(np.abs(fn[slip] - glim[slip]).max()) if slip.any() else 0.0,
                      misalignment=np.arccos(cosang), energy=float(energy), ratio=fn / glim)
