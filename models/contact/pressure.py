"""Normal contact pressure of Sec. 4.2: elliptic patch (4.1), geometry, the
Fourier-Michell thin-layer solution (4.5)-(4.7) and the semi-analytic P_n (4.8).

Default patch coefficients (ASSUMED; the coefficients of [102] are not in the text):
L_i = a_i(P) F_z^{b_i(P)} with b_i = 1/2 (a torus deflecting linearly in F_z has
L ~ sqrt(deflection)), a_i(P) = exp(a_i1 P + a_i0) with a_i1 = -1/(2 P_0) (L ~ P^-1/2
to first order about P_0 = 69 kPa) and a_i0 chosen so that at P_air = 69 kPa,
F_z = 267 N the patch is L_x = 3.58 cm, L_y = 2.10 cm: the c = 0.2 cm centred grid
then holds exactly N = 591 beams (Table 4.2), and L_x/L_y = 1.70.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import eval_legendre

from singletrack._validate import in_range, positive
from singletrack.errors import ConfigError

__all__ = [
    "PatchCoefficients",
    "DEFAULT_PATCH",
    "patch_radii",
    "patch_geometry",
    "FourierMichell",
    "fourier_michell",
    "normal_pressure",
    "tilted_pressure",
]

_P0 = 69e3
_F0 = 267.0
_L0 = (0.0358, 0.0210)


@dataclass(frozen=True)
class PatchCoefficients:
    """Coefficients of (4.1), SI (P_air in Pa, F_z in N, L in m).

    a_i(P) = exp(a_i2 P^2 + a_i1 P + a_i0), b_i(P) = b_i2 P^2 + b_i1 P + b_i0.
    """

    ax: tuple[float, float, float]
    bx: tuple[float, float, float]
    ay: tuple[float, float, float]
    by: tuple[float, float, float]


def _default_coeffs() -> PatchCoefficients:
    a1 = -0.5 / _P0
    ax0 = np.log(_L0[0] / _F0 ** 0.5) - a1 * _P0
    ay0 = np.log(_L0[1] / _F0 ** 0.5) - a1 * _P0
    return PatchCoefficients(ax=(0.0, a1, float(ax0)), bx=(0.0, 0.0, 0.5),
                             ay=(0.0, a1, float(ay0)), by=(0.0, 0.0, 0.5))


DEFAULT_PATCH = _default_coeffs()


def patch_radii(P_air: float, F_z: float, coeffs: PatchCoefficients = DEFAULT_PATCH) -> tuple[float, float]:
    """(L_x, L_y) of (4.1), m.  P_air in Pa, F_z in N."""
    positive("P_air", P_air, unit="Pa")
    positive("F_z", F_z, unit="N")
    out = []
    for a, b in ((coeffs.ax, coeffs.bx), (coeffs.ay, coeffs.by)):
        ai = np.exp(a[0] * P_air ** 2 + a[1] * P_air + a[2])
        bi = b[0] * P_air ** 2 + b[1] * P_air + b[2]
        out.append(float(ai * F_z ** bi))
    return out[0], out[1]


def patch_geometry(Lx: float, Ly: float, R_o: float) -> tuple[float, float]:
    """H = sqrt(R_o^2 - L_x^2) and R_c = ((R_o - H)^2 + L_y^2)/(2 (R_o - H)) of Sec. 4.2.1, m."""
    in_range("Lx", Lx, 0.0, R_o, unit="m", closed=(False, False))
    positive("Ly", Ly, unit="m")
    H = float(np.sqrt(R_o ** 2 - Lx ** 2))
    d = R_o - H
    return H, float((d * d + Ly * Ly) / (2 * d))


def _h_n(n_hat, rho, G, nu):
    """h_n of (4.7), 1/Pa."""
    r2 = rho ** (2 * n_hat)
    r4 = rho ** (4 * n_hat)
    r2m = rho ** (2 * n_hat - 2)
    num = n_hat * ((2 * nu - 1) * (r2 - 1) ** 2 + 2 * n_hat * (nu - 1) * (r4 - 1)
                   - n_hat ** 2 * r2m * (rho ** 2 - 1) * (rho ** 2 + 3 - 4 * nu))
    den = 2 * G * (n_hat ** 2 - 1) * ((r2 - 1) ** 2 - n_hat ** 2 * r2m * (rho ** 2 - 1) ** 2)
    return num / den


@dataclass(frozen=True)
class FourierMichell:
    """Nystrom solution of (4.6) and the contact stress (4.5).

    Attributes
    ----------
    theta_c : float
        Normalised contact half-angle pi theta_c/theta_0, rad.
    nodes, weights, phi : ndarray, shape (m,)
        Gauss-Legendre nodes on [0, theta_c], weights and phi at the nodes, Pa.
    n_terms : int
        Legendre terms in K(t, s).
    """

    theta_c: float
    nodes: np.ndarray
    weights: np.ndarray
    phi: np.ndarray
    n_terms: int
    theta_0: float
    R_o: float
    rho: float
    G: float
    nu: float

    def _kernel(self, t, s):
        n = np.arange(1, self.n_terms + 1)
        n_hat = n * np.pi / self.theta_0
        coef = n * (1 - self.G / (1 - self.nu) * _h_n(n_hat, self.rho, self.G, self.nu))
        ct, cs = np.cos(np.atleast_1d(t)), np.cos(np.atleast_1d(s))
        Lt = np.array([eval_legendre(k, ct) for k in range(self.n_terms + 1)])  # (n+1, len t)
        Ls = np.array([eval_legendre(k, cs) for k in range(self.n_terms + 1)])
        At = Lt[1:] + Lt[:-1]
        As = Ls[1:] + Ls[:-1]
        return -0.5 * np.tan(np.atleast_1d(t) / 2)[:, None] * ((coef[:, None] * At).T @ As)

    def _rhs(self, t):
        return -self.G / (np.sqrt(2) * (1 - self.nu)) * (self.theta_0 / np.pi) ** 2 * np.sin(t)

    def phi_at(self, t):
        """Nystrom interpolant phi(t) = rhs(t) - sum_k w_k K(t, s_k) phi_k, Pa."""
        t = np.atleast_1d(np.asarray(t, float))
        return self._rhs(t) - self._kernel(t, self.nodes) @ (self.weights * self.phi)

    def sigma_rr(self, theta_hat, n_quad: int = 64):
        """(4.5) at normalised angles |theta_hat| < theta_c, Pa (zero outside).

        The 1/sqrt(cos theta - cos t) endpoint singularity is removed by
        cos t = cos theta - (cos theta - cos theta_c) tau^2.
        """
        th = np.abs(np.atleast_1d(np.asarray(theta_hat, float)))
        out = np.zeros_like(th)
        xg, wg = np.polynomial.legendre.leggauss(n_quad)
        tau = 0.5 * (xg + 1)
        wt = 0.5 * wg
        for k, a in enumerate(th):
            if a >= self.theta_c:
                continue
            D = np.cos(a) - np.cos(self.theta_c)
            ct = np.cos(a) - D * tau ** 2
            t = np.arccos(np.clip(ct, -1, 1))
            integrand = self.phi_at(t) * 2 * np.sqrt(D) / np.sin(t)
            out[k] = np.cos(a / 2) * np.sum(wt * integrand)
        return out

    def sigma_rr_x(self, x):
        """sigma_rr at road coordinate x (m): theta_hat = pi x/(theta_0 R_o), Pa."""
        return self.sigma_rr(np.pi * np.asarray(x, float) / (self.theta_0 * self.R_o))


def fourier_michell(Lx: float, R_o: float, h: float | None = None, rho: float | None = None,
                    G: float = 3.9e6, nu: float = 0.49, theta_0: float = np.pi / 4,
                    n_nodes: int = 48, n_terms: int = 60) -> FourierMichell:
    """Solve the Fredholm equation (4.6) by Gauss-Legendre Nystrom quadrature.

    Parameters
    ----------
    Lx : float
        Contact half-length, m (theta_c = asin(Lx/R_o)).
    R_o : float
        Outer radius, m.
    h : float, optional
        Half layer thickness, m; rho = (R_o - 2h)/R_o.  Or give ``rho``.
    G, nu, theta_0 : float
        Shear modulus (Pa), Poisson's ratio, cross-section angle (rad).
    n_nodes, n_terms : int
        Quadrature nodes and Legendre terms (see the convergence test).
    """
    if rho is None:
        if h is None:
            raise ConfigError("h = None, rho = None; accepted: h (half layer thickness, m) or rho = R_i/R_o")
        rho = (R_o - 2 * h) / R_o
    in_range("rho", rho, 0.0, 1.0, closed=(False, False))
    in_range("Lx", Lx, 0.0, R_o, unit="m", closed=(False, False))
    theta_c = np.pi * np.arcsin(Lx / R_o) / theta_0
    if theta_c >= np.pi:
        raise ConfigError(f"Lx = {Lx!r} m with theta_0 = {theta_0!r}: normalised contact angle "
                          f"pi asin(Lx/R_o)/theta_0 = {theta_c!r}; accepted: < pi (Lx too large for theta_0)")
    xg, wg = np.polynomial.legendre.leggauss(int(n_nodes))
    nodes = 0.5 * theta_c * (xg + 1)
    weights = 0.5 * theta_c * wg
    fm = FourierMichell(theta_c, nodes, weights, np.zeros(n_nodes), int(n_terms), theta_0, R_o, rho, G, nu)
    Kmat = fm._kernel(nodes, nodes)
    A = np.eye(n_nodes) + Kmat * weights[None, :]
    phi = np.linalg.solve(A, fm._rhs(nodes))
    return FourierMichell(theta_c, nodes, weights, phi, int(n_terms), theta_0, R_o, rho, G, nu)


def normal_pressure(Lx: float, Ly: float, F_z: float, fm: FourierMichell):
    """Semi-analytic P_n(x, y) of (4.8) as a callable (x, y) -> Pa.

    The 1-D stress sigma_rr(x) is extended to the ellipse self-similarly,
    sigma_rr(x, y) = sigma_rr(L_x r_e), r_e = sqrt(x^2/L_x^2 + y^2/L_y^2)
    (Remark 4.1 gives no 2-D formula; ASSUMED).  The uniform term of (4.8)
    makes int_P P_n dS = F_z exactly (by 2-D quadrature in elliptic coordinates).
    """
    positive("F_z", F_z, unit="N")
    r = np.linspace(0, 1, 401)
    s1 = -fm.sigma_rr_x(Lx * r)
    # int over ellipse = 2 pi Lx Ly int_0^1 s(r) r dr
    integral = 2 * np.pi * Lx * Ly * np.trapezoid(s1 * r, r)
    S = np.pi * Lx * Ly
    uniform = (F_z - integral) / S

    def pn(x, y):
        re = np.sqrt((np.asarray(x) / Lx) ** 2 + (np.asarray(y) / Ly) ** 2)
        val = np.interp(re, r, s1) + uniform
        return np.where(re <= 1.0, val, 0.0)

    return pn


def tilted_pressure(pressure, Lx: float, kappa: float):
    """Asymmetric P_n of Remark 4.2: ``P_n(x, y) (1 + kappa x / L_x)``, Pa.

    Remark 4.2 reports that under a friction force the peaks of P_n shift toward
    the leading edge, without a magnitude.  A linear tilt is the lowest-order such
    change; for a P_n even in x it leaves F_z = int P_n dS unchanged.  ``kappa > 0``
    raises the pressure on the x > 0 side (the leading edge in the convention of
    :class:`~singletrack.models.contact.beam_spring.BeamNetwork`).

    Parameters
    ----------
    pressure : callable (x, y) -> Pa
        Symmetric P_n, e.g. from :func:`normal_pressure`.
    Lx : float
        Patch half length, m.
    kappa : float
        Tilt, dimensionless, |kappa| < 1 (P_n stays positive).

    Returns
    -------
    callable (x, y) -> Pa
    """
    positive("Lx", Lx, unit="m")
    in_range("kappa", kappa, -1.0, 1.0, closed=(False, False))  # P_n must stay > 0

    def pn(x, y):
        return pressure(x, y) * (1.0 + kappa * np.asarray(x, dtype=float) / Lx)

    return pn
