"""Balance controllers of Ch.3 and Ch.6, each a `Controller` with a symbolic control law.

* `SlidingModeSteering` -- (3.9) on the simplified model (3.8), steering saturated at ``pi/3``;
* `GyroEnergyShaping` -- the orbital energy-shaping law (3.21)-(3.26) with the limits (3.16);
* `HierarchicalSMC` -- the coupled SMC (6.5)-(6.10) with switching lambda (6.13), optionally
  with the NDOB (6.6) of `singletrack.mpc.ndob`.

Each memoryless law is also a CasADi expression (`law`), so the DOA tools build
vectorized closed loops from the same code the simulator runs.

(3.9) prints ``dphi_g`` on its left side; substituting it in (3.8) gives (3.10)
only if it is the steering angle ``phi_g`` itself (errata).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from singletrack._validate import positive
from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.models.stationary_bicycle import ALPHA_SIMPLIFIED, PHI_G_MAX
from singletrack.mpc.ndob import DisturbanceObserver, NDOBOptions

__all__ = ["SMCOptions", "SlidingModeSteering", "GyroOptions", "GyroEnergyShaping", "HSMCOptions",
           "HierarchicalSMC"]


def _sat(v, lim):
    return ca.fmin(ca.fmax(v, -lim), lim)


@dataclass(frozen=True)
class SMCOptions:
    """Gains of (3.9): sliding surface ``s = phi_b + lam dphi_b``; steering limit (rad)."""

    K: float = 20.0
    lam: float = 1.0
    phi_g_max: float = PHI_G_MAX

    def __post_init__(self) -> None:
        for k in ("K", "lam", "phi_g_max"):
            positive(f"SMCOptions.{k}", getattr(self, k))


class SlidingModeSteering:
    """Sliding-mode steering balance (3.9) of the stationary bicycle, designed on (3.8).

    Parameters
    ----------
    model : Model
        A `stationary_bicycle` model (either form); its parameter values are used.
    options : SMCOptions
    """

    def __init__(self, model: Model, options: SMCOptions = SMCOptions()) -> None:
        if "phi_g" not in model.u or "phi_b" not in model.x:
            raise ConfigError(f"SlidingModeSteering: model {model.name!r} is not a stationary_bicycle model")
        self.model, self.options = model, options
        x = ca.SX.sym("x", 2)
        self._fn = ca.Function("smc", [x], [self.law(x)])

    def law(self, x, p=None):
        """Saturated control ``phi_g(x)`` (rad) as a CasADi expression of ``x = [phi_b, dphi_b]``."""
        q = dict(zip(self.model.parameter_names, self.model.p_default if p is None else p))
        inertia = q["I_x"] + q["m"] * q["h_b"] ** 2
        f1 = q["m"] * q["g"] * ca.sin(x[0]) / inertia * (q["h_b"] + ALPHA_SIMPLIFIED * q["R_t"] * q["l_b"] / q["l"])
        gain = q["l_t"] * math.cos(q["xi"]) - 12 * q["R_t"] * q["xi"] / math.pi**2 * (1 - math.sqrt(3) / 2)
        f2 = q["m"] * q["g"] * q["l_b"] * ca.cos(x[0]) / (inertia * q["l"]) * gain
        K, lam = self.options.K, self.options.lam
        s = x[0] + lam * x[1]
        return _sat((-x[1] - lam * f1 - K * s) / (lam * f2), self.options.phi_g_max)

    def reset(self, t0: float, x0) -> None:
        """Memoryless: nothing to reset."""

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        """Steering angle ``[phi_g]`` (rad) and ``{"saturated": bool}``."""
        x = np.asarray(y, dtype=float)
        u = float(self._fn(x))
        return np.array([u]), {"saturated": bool(abs(u) >= self.options.phi_g_max * (1 - 1e-12))}


@dataclass(frozen=True)
class GyroOptions:
    """Gains of (3.21)-(3.26); b = 1, k2 = 1 as for Fig. 3.8.

    ``k1`` and the target amplitude ``phi_d`` (x_1^d, rad) are not given in the text (assumed).
    ``k1 = 0.01`` follows from a time-scale argument (`GyroEnergyShaping.loop_rates`): v1 of
    (3.26) drives both ``Delta E`` (rate ``m h_b (g+b) k2 <x2^2>``, 0.75 k2 /s on a 3 deg orbit)
    and ``w = x3 + L x2`` (rate ``(L g / h_b) alpha k1 k2``, 66 k1 k2 /s). With k1 = 1 the w-loop is
    ~90x faster, w slaves to ``-Delta E x2 / (alpha k1)`` and the energy pumping averages to zero
    over a swing: V of Sec. 3.3.3 decreases by only 14 % in 60 s. k1 <~ 1/90 restores convergence.
    """

    b: float = 1.0
    k1: float = 0.01
    k2: float = 1.0
    phi_d: float = math.radians(2.0)

    def __post_init__(self) -> None:
        for k in ("b", "k1", "k2"):
            positive(f"GyroOptions.{k}", getattr(self, k))
        if not (math.isfinite(self.phi_d) and 0 <= self.phi_d < math.pi / 2):
            raise ConfigError(f"GyroOptions.phi_d = {self.phi_d!r}; accepted: 0 <= phi_d < pi/2")


class GyroEnergyShaping:
    """Energy-shaping orbital gyro balance (3.24)-(3.26) with pivot limits (3.16).

    Parameters
    ----------
    model : Model
        A `gyro_bicycle` model of form "velocity" or "simplified" (states phi_b, dphi_b, s_w).
    options : GyroOptions
        ``k1`` is not given in the text (assumed 0.01, see `GyroOptions`).
    """

    def __init__(self, model: Model, options: GyroOptions = GyroOptions()) -> None:
        if "s_w" not in model.x:
            raise ConfigError(f"GyroEnergyShaping: model {model.name!r} needs state 's_w' (velocity/simplified form)")
        self.model, self.options = model, options
        q = dict(zip(model.parameter_names, model.p_default))
        a = model.info.assumptions
        self.s_max, self.u_max = a.s_w_max, a.u_w_max
        m, h, g, Iwz, ws, b = q["m"], q["h_b"], q["g"], q["I_wz"], q["omega_s"], options.b
        self.L = (g + b) * m * h**2 / (Iwz * b * ws)           # (3.22)
        self.alpha = g / (b * Iwz * ws)                          # (3.25)
        self.E_d = m * h * b * (1 - math.cos(options.phi_d))
        self._q = (m, h, b)
        x = ca.SX.sym("x", 3)
        self._fn = ca.Function("gyro", [x], [self.law(x)])
        self._V = ca.Function("V", [x], [self.lyapunov(x)])

    def loop_rates(self, amplitude: float | None = None) -> dict:
        """Rates (1/s) of the two loops v1 drives, on the orbit (3.21) of ``amplitude`` (rad, default phi_d).

        From (3.20) with (3.24): ``dDeltaE/dt = -m h_b (g+b) x2 v1`` and ``dw/dt = -(L g / h_b) v1``,
        ``w = x3 + L x2``; with (3.26) each term alone gives the rates ``energy = m h_b (g+b) k2 <x2^2>``
        (``<x2^2> = (b/h_b) amplitude^2 / 2`` on the small-amplitude pendulum orbit) and
        ``w = (L g / h_b) alpha k1 k2``. ``ratio = w / energy``; the orbit converges at a useful
        rate only for ratio <~ 1.
        """
        m, h, b = self._q
        o = self.options
        a = o.phi_d if amplitude is None else float(amplitude)
        q = dict(zip(self.model.parameter_names, self.model.p_default))
        energy = m * h * (q["g"] + b) * o.k2 * (b / h) * a**2 / 2
        w = self.L * q["g"] / h * self.alpha * o.k1 * o.k2
        return {"energy": energy, "w": w, "ratio": w / energy}

    def energy_error(self, x):
        """``Delta E = E(x_b) - E_d``, J."""
        m, h, b = self._q
        return 0.5 * m * h**2 * x[1] ** 2 + m * h * b * (1 - ca.cos(x[0])) - self.E_d

    def lyapunov(self, x):
        """V of Sec. 3.3.3: ``Delta E^2/2 + k1 (x3 + L x2)^2 / 2``."""
        return 0.5 * self.energy_error(x) ** 2 + 0.5 * self.options.k1 * (x[2] + self.L * x[1]) ** 2

    def law(self, x, p=None):
        """Pivot velocity ``u_w(x)`` (1/s), (3.24) with (3.26), clipped to (3.16)."""
        m, h, b = self._q
        o = self.options
        v1 = o.k2 * (self.energy_error(x) * x[1] + self.alpha * o.k1 * (x[2] + self.L * x[1]))
        u = _sat(self.L * b / h * (ca.sin(x[0]) + v1), self.u_max)
        u = ca.if_else(x[2] >= self.s_max, ca.fmin(u, 0), u)
        return ca.if_else(x[2] <= -self.s_max, ca.fmax(u, 0), u)

    def reset(self, t0: float, x0) -> None:
        """Memoryless: nothing to reset."""

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        """Pivot velocity ``[u_w]`` and ``{"V": Lyapunov value}``."""
        x = np.asarray(y, dtype=float)
        return np.array([float(self._fn(x))]), {"V": float(self._V(x))}


@dataclass(frozen=True)
class HSMCOptions:
    """Gains of (6.5)-(6.13); ``gamma=None`` disables the NDOB (the plain hierarchical SMC).

    ``switching=True`` is lambda of (6.13); False keeps ``lambda = +lam0``. With Table 6.1 and
    a 1 ms sample-and-hold loop the switching law chatters and diverges from the x0 of Sec. 6.2.3,
    while the fixed ``+lam0`` converges (see the report).
    """

    c1: float = 0.4
    c2: float = 1.0
    lam0: float = 0.4
    K: float = 25.0
    gamma: float | None = 3.0
    switching: bool = True

    def __post_init__(self) -> None:
        for k in ("c1", "c2", "lam0", "K"):
            positive(f"HSMCOptions.{k}", getattr(self, k))


class HierarchicalSMC:
    """Coupled SMC (6.9)-(6.10) with switching lambda (6.13) and optional NDOB (6.6).

    Parameters
    ----------
    model : Model
        The `rider_bicycle` model (controls ``u``, ``tau_h``); returns ``[u, 0]`` -- the
        controller never sets the human torque slot.
    options : HSMCOptions
    """

    def __init__(self, model: Model, options: HSMCOptions = HSMCOptions()) -> None:
        if "tau_h" not in model.u:
            raise ConfigError(f"HierarchicalSMC: model {model.name!r} is not the rider_bicycle model")
        self.model, self.options = model, options
        x = ca.SX.sym("x", 4)
        out = model.output_function(x, ca.DM.zeros(2), model.p_default)
        names = model.output_names
        terms = [out[names.index(k)] for k in ("f1", "f2", "b1", "b2", "b1w", "b2w")]
        self._terms = ca.Function("terms", [x], terms)
        self.observer = None
        if options.gamma is not None:
            b1w0 = float(self._terms(np.zeros(4))[4])
            self.observer = DisturbanceObserver(NDOBOptions(options.gamma), b1w0)
        self._u_prev = 0.0

    def reset(self, t0: float, x0) -> None:
        """Start the observer at ``d_hat = 0``."""
        x0 = np.asarray(x0, dtype=float)
        self._u_prev = 0.0
        if self.observer is not None:
            self.observer.reset(t0, x0[1])

    def law(self, x, d_hat=0.0):
        """Steering input ``u(x)`` (N m) of (6.8)-(6.10), (6.13) as a CasADi expression, ``x`` (4,).

        ``d_hat`` is the disturbance estimate (N m). With the NDOB configured the law carries its
        ``S (b_2w + lam b_1w)^2 / beta`` term; with ``tau_h = 0`` and ``d_hat(0) = 0`` the error
        dynamics (6.7) keep ``d_hat = 0`` exactly, so ``law(x, 0)`` is then the whole closed loop.
        """
        o = self.options
        s1, s2 = o.c1 * x[0] + x[1], o.c2 * x[2] + x[3]                     # (6.5)
        lam = ca.if_else(s1 * s2 >= 0, o.lam0, -o.lam0) if o.switching else o.lam0   # (6.13)
        return self._law(x, lam, d_hat)

    def _law(self, x, lam, d_hat=0.0, terms=None):
        """(6.8)-(6.10) for a given lambda (number or expression, any sign) and estimate d_hat.

        ``terms``: ``(f1, f2, b1, b2, b1w, b2w)`` already evaluated at ``x`` (default: `_terms`).
        """
        f1, f2, b1, b2, b1w, b2w = self._terms(x) if terms is None else terms
        o = self.options
        s1, s2 = o.c1 * x[0] + x[1], o.c2 * x[2] + x[3]                     # (6.5)
        S = lam * s1 + s2
        u1 = -(f1 + o.c1 * x[1]) / b1                                      # (6.8)
        u2 = -(f2 + o.c2 * x[3]) / b2
        bw = b2w + lam * b1w
        brace = o.K * S + b2 * u1 + lam * b1 * u2
        if self.observer is not None:
            brace += bw * d_hat + S * bw**2 / self.observer.beta(b1w)     # (6.10)
        return u1 + u2 - brace / (b2 + lam * b1)                           # (6.9)

    def sliding_eigenvalues(self, lam: float | None = None) -> np.ndarray:
        """Eigenvalues (1/s) of the closed loop linearized at the upright, ``tau_h = 0``, for a fixed lambda.

        One is ``-K`` (the reaching of S = 0); the other three are the sliding (zero) dynamics on
        S = 0. ``lam`` defaults to ``+lam0``. With Table 6.1 and the Sec. 6.2.3 gains ``+lam0``
        gives a Hurwitz set and ``-lam0`` a positive eigenvalue: the switching law (6.13)
        alternates between a stable and an unstable sliding motion.
        """
        lam = self.options.lam0 if lam is None else float(lam)
        x = ca.SX.sym("x", 4)
        xdot = self.model.f(x, ca.vertcat(self._law(x, lam), 0), self.model.p_default)
        J = ca.Function("J", [x], [ca.jacobian(xdot, x)])
        return np.linalg.eigvals(np.array(J(np.zeros(4))))

    def equilibrium(self, tau_h: float) -> np.ndarray:
        """Rest state (rad, rad/s) the closed loop can hold under a constant rider torque ``tau_h`` (N m).

        At rest the rider row of (6.3) has no steering input: ``-m_h g h_h sin(phi_h) = tau_h``. The
        controller can only enforce S = 0 (6.12): ``lam0 c1 phi_b + c2 phi_h = 0``. So the upright
        is not an equilibrium for ``tau_h != 0`` and s1, s2 -> 0 (Theorem 6.2) cannot hold;
        ``phi_h = asin(-tau_h / (m_h g h_h))``, ``phi_b = -c2 phi_h / (lam0 c1)``.
        """
        q = dict(zip(self.model.parameter_names, self.model.p_default))
        arg = -float(tau_h) / (q["m_h"] * q["g"] * q["h_h"])
        if abs(arg) >= 1:
            raise ConfigError(f"equilibrium: tau_h = {tau_h!r} N m exceeds m_h g h_h; no rest state exists")
        o = self.options
        phi_h = math.asin(arg)
        return np.array([-o.c2 * phi_h / (o.lam0 * o.c1), 0.0, phi_h, 0.0])

    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        """Control ``[u, 0]`` (N m) and ``{"d_hat", "S", "lam"}``."""
        x = np.asarray(y, dtype=float)
        f1, f2, b1, b2, b1w, b2w = (float(v) for v in self._terms(x))
        o = self.options
        d_hat = 0.0
        if self.observer is not None:
            d_hat = self.observer.update(t, x[1], f1, b1, b1w, self._u_prev)
        s1, s2 = o.c1 * x[0] + x[1], o.c2 * x[2] + x[3]                     # (6.5)
        lam = o.lam0 if (s1 * s2 >= 0 or not o.switching) else -o.lam0    # (6.13)
        S = lam * s1 + s2
        u = float(self._law(x, lam, d_hat, terms=(f1, f2, b1, b2, b1w, b2w)))  # (6.8)-(6.10)
        self._u_prev = u
        return np.array([u, 0.0]), {"d_hat": d_hat, "S": S, "lam": lam}
