"""EIC trajectory tracking of the Ch.2 motorcycle (§2.5): the dissertation's baseline.

The external/internal convertible (EIC) design of §2.5, built on the *derived*
model (`singletrack.models.ch2_motorcycle`) rather than on the printed
(2.34)-(2.36) (see docs/errata.md):

1. **Dynamic extension (2.44).**  The body accelerations of C2, ``a = (a_rx,
   a_ry)``, become states of the controller; the inputs are their rates
   ``(u_rx, u_ry)`` and the yaw acceleration ``u_psi = psi_ddot``.
2. **External subsystem (2.45)-(2.48a).**  ``(X, Y)''' = U + u_J`` with
   ``U = R(psi)(2 psi_dot J a - psi_dot^2 v)`` and ``u_J = R u_r + R J v u_psi``
   (derived here; it equals the printed (2.45)-(2.46)).  The tracking law
   (2.50) is a jerk command with Hurwitz gains ``s^3 + b3 s^2 + b2 s + b1``;
   with ``u_psi^ext = 0`` (2.52)-(2.53), ``u_r^ext = R^T(-U + u^ext)``.
3. **Internal equilibrium (2.54).**  ``F(phi_e) = 0`` is the roll equation at
   rest in roll with ``u_psi = 0``, taken from the model's own roll row; for
   the point-mass frame it is exactly (2.54).  Its directional derivatives
   along the nominal external vector field ``N_ext`` (2.51) are computed by
   CasADi's algorithmic differentiation (App. C is the hand-derived check:
   ``tests/test_eic.py``).  The dynamic inverter (2.59)-(2.60) tracks the root:
   ``d phi_e_hat/dt = -beta F(phi_e_hat) + L_N phi_e``.
4. **Internal control (2.56)-(2.58).**  ``u_psi`` makes the roll acceleration
   equal ``L_N^2 phi_e - a1 (phi_b - phi_e) - a2 (phi_b_dot - L_N phi_e)``;
   then ``omega_sigma = (l u_psi - sigma a_rx)/v_rx`` from ``l psi_dot = sigma v_rx``.
5. **Input transformation (2.42) with Remarks 2.3-2.4.**  The slips that
   realize ``a`` are found from the model's implicit equations: the roll row
   gives ``phi_ddot``, hence the loads (2.31); the longitudinal row fixes the
   total longitudinal force; the lateral row is met through the front
   braking force, whose lateral component is ``sigma F_fx / sqrt(1+sigma^2)``.
   That channel vanishes at ``sigma = 0`` (Remark 2.4: ``B_22`` singular), so
   the front force is a damped least-squares blend of the lateral-row solution
   and the Remark 2.3 split (front brakes first, rear alone for traction),
   which is exact for ``|sigma| >> sigma_blend`` and the Remark 2.4 split at
   ``sigma = 0``; it is continuous in ``sigma``.  The front tire only brakes;
   slips are inverted through the tire law by Newton's method on its
   monotone branch and clipped at ``lambda_sm``; every clip is in the info dict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from singletrack._validate import positive
from singletrack.errors import ConfigError
from singletrack.models.ch2_motorcycle import motorcycle_actuator_limits, motorcycle_info
from singletrack.models.core import Model, rk4
from singletrack.models.limits import ActuatorLimits
from singletrack.ocp.paths import require_continuity

__all__ = ["EICGains", "EICLimits", "EIC_INPUTS", "EICTracking", "require_c4", "eic_symbolic"]


@dataclass(frozen=True)
class EICGains:
    """Gains of the EIC controller (the dissertation prints none).

    The defaults were chosen from a scan on steady circles (R = 25, 40, 100 m at
    8, 12, 20 m/s, 0.5 m initial offset; ``bench/eic_gain_scan.py``): the
    internal (roll) loop must stay slow, ``internal_frequency <= 2`` rad/s at
    20 m/s, because the lateral acceleration the design treats as an input is
    only weakly assignable through the front braking force (docs/errata.md).

    Attributes
    ----------
    external_pole : float
        Triple real pole of the external error dynamics, 1/s: ``b3 = 3p, b2 = 3p^2, b1 = p^3``
        (``s^3 + b3 s^2 + b2 s + b1`` Hurwitz, (2.50)).
    internal_frequency, internal_damping : float
        Natural frequency (rad/s) and damping of the roll error dynamics
        ``s^2 + a2 s + a1`` (2.56b): ``a1 = w^2``, ``a2 = 2 zeta w``.
    inverter_gain : float
        ``beta`` of the dynamic inverter (2.60), 1/s per (m/s^2): the inverter
        converges at the rate ``beta dF/dphi`` (~ ``beta g``).
    sigma_blend : float
        Steering level below which the lateral row yields to the Remark 2.4 split:
        the lateral row's weight is ``sigma^2 / (sigma^2 + sigma_blend^2)``.  The
        literal (2.42) is ``sigma_blend -> 0``.  With the §2.6.3 noise on ``v_ry``
        (0.02 m/s) that literal inversion amplifies the lateral-force error by
        ``1/sigma`` and saturates the front brake; the default 1.0 keeps the
        lateral row as a weak preference (``bench/eic_blend_scan.py``).
    """

    external_pole: float = 0.8
    internal_frequency: float = 2.0
    internal_damping: float = 1.0
    inverter_gain: float = 2.0
    sigma_blend: float = 1.0

    def __post_init__(self) -> None:
        for name in ("external_pole", "internal_frequency", "internal_damping", "inverter_gain", "sigma_blend"):
            positive(f"EICGains.{name}", getattr(self, name))

    @property
    def b(self) -> tuple[float, float, float]:
        """``(b1, b2, b3)`` of (2.50)."""
        p = self.external_pole
        return (p**3, 3 * p**2, 3 * p)

    @property
    def a(self) -> tuple[float, float]:
        """``(a1, a2)`` of (2.56b)."""
        w, z = self.internal_frequency, self.internal_damping
        return (w**2, 2 * z * w)


#: The controls EIC commands, in the order of its control vector ``(omega_sigma, lambda_fs, lambda_rs)``.
EIC_INPUTS = ("omega_sigma", "lambda_fs", "lambda_rs")


@dataclass(frozen=True)
class EICLimits:
    """Physical limits; the controller clips to them and records each clip.

    Attributes
    ----------
    actuator : ActuatorLimits
        Input limits by control name: ``omega_sigma`` = d sigma/dt (1/s), the slip
        ratios ``lambda_fs`` (front brakes only) and ``lambda_rs`` (1). Default
        `motorcycle_actuator_limits` (``|omega_sigma| <= 1``, slips at the peaks
        lambda_sm of Table 2.1, beyond which the tire law falls and the slip is
        unstable): the same object the plant is clipped with in `simulate`, so
        EIC clips as the plant does. A mapping name -> (lo, hi) is converted.
    sigma_max : float
        |sigma| (kinematic steering tan(phi_g)), 1.
    v_min : float
        Speed below which divisions by v_rx use v_min, m/s.
    """

    actuator: ActuatorLimits = field(default_factory=motorcycle_actuator_limits)
    sigma_max: float = 0.5
    v_min: float = 1.0

    def __post_init__(self) -> None:
        act = self.actuator if isinstance(self.actuator, ActuatorLimits) else ActuatorLimits(self.actuator)
        bounds = act.as_dict()
        if any(n not in bounds or not all(map(math.isfinite, bounds[n])) for n in EIC_INPUTS):
            raise ConfigError(f"EICLimits.actuator = {bounds!r}; accepted: finite limits of {list(EIC_INPUTS)} "
                              "(motorcycle_actuator_limits)")
        object.__setattr__(self, "actuator", act)
        positive("EICLimits.sigma_max", self.sigma_max)
        positive("EICLimits.v_min", self.v_min, unit="m/s")


def require_c4(reference, who: str) -> None:
    """Refuse a reference that is not C^4 (eq. 2.50 needs C^3; the inverter's L_N^2 phi_e needs C^4)."""
    if not hasattr(reference, "evaluate"):
        raise ConfigError(f"{who}: reference of type {type(reference).__name__} has no evaluate(t, order); "
                          "accepted: a singletrack.ocp.paths trajectory")
    require_continuity(reference, 4, who)


@dataclass(frozen=True)
class EICSymbolic:
    """The EIC laws as CasADi Functions of the extended external state (for the controller and the tests).

    ``w = (X, Y, psi, r, v_rx, v_ry, a_rx, a_ry)`` with ``r = psi_dot``, and the
    reference ``ref = (X_d, X_d', ..., X_d'''', Y_d, ..., Y_d'''')``.

    Attributes
    ----------
    external : casadi.Function
        ``(w, ref) -> (u_r_ext (2), u_ext (2), X_ddot (2), N_ext (8))``.
    equilibrium : casadi.Function
        ``(phi, w, ref) -> (F, dF/dphi, L_N phi_e, L_N^2 phi_e)``, with the Lie derivatives evaluated at
        ``phi_e = phi``.
    roll : casadi.Function
        ``(x, a, u_psi) -> phi_ddot`` of the model (its roll row), ``x`` the model state.
    """

    external: ca.Function
    equilibrium: ca.Function
    roll: ca.Function


def eic_symbolic(model: Model, p, gains: EICGains) -> EICSymbolic:
    """Build the EIC laws symbolically from the model's implicit roll row and the gains.

    Parameters
    ----------
    model : Model
        A `singletrack.models.motorcycle` model (its ``info.implicit`` is used).
    p : array_like, shape (n_p,)
        Parameters of the prediction model.
    gains : EICGains
    """
    implicit = motorcycle_info(model, "EIC").implicit
    p = ca.DM(np.asarray(p, dtype=float))
    l = float(p[model.p.index("l")])
    h_b = float(p[model.p.index("h_b")])
    b1, b2, b3 = gains.b

    w = ca.SX.sym("w", 8)
    X, Y, psi, r, vx, vy, ax, ay = (w[i] for i in range(8))
    ref = ca.SX.sym("ref", 10)
    Xd, Yd = ref[0:5], ref[5:10]
    c, s = ca.cos(psi), ca.sin(psi)
    R = ca.blockcat([[c, -s], [s, c]])
    J = ca.DM([[0, -1], [1, 0]])
    v = ca.vertcat(vx, vy)
    a = ca.vertcat(ax, ay)
    pos = ca.vertcat(X, Y)
    vel = ca.mtimes(R, v)
    acc = ca.mtimes(R, a + r * ca.mtimes(J, v))
    U = ca.mtimes(R, 2 * r * ca.mtimes(J, a) - r**2 * v)  # (2.45)
    u_ext = ca.vertcat(
        Xd[3] - b1 * (pos[0] - Xd[0]) - b2 * (vel[0] - Xd[1]) - b3 * (acc[0] - Xd[2]),
        Yd[3] - b1 * (pos[1] - Yd[0]) - b2 * (vel[1] - Yd[1]) - b3 * (acc[1] - Yd[2]),
    )  # (2.50)
    u_r = ca.mtimes(R.T, -U + u_ext)  # (2.53), u_psi^ext = 0
    # Nominal external vector field (2.51) on (w, ref): psi_ddot = u_psi^ext = 0, a_dot = u_r^ext.
    N_w = ca.vertcat(vel, r, 0, a, u_r)
    N_ref = ca.vertcat(Xd[1:5], 0, Yd[1:5], 0)
    external = ca.Function("eic_external", [w, ref], [u_r, u_ext, acc, N_w], ["w", "ref"],
                           ["u_r", "u_ext", "acc", "N_w"])

    # Internal equilibrium from the model's roll row: phi_dot = 0, psi_ddot = 0, body accelerations a.
    phi = ca.SX.sym("phi")
    sigma = r * l / vx
    omega0 = -sigma * ax / vx  # psi_ddot = (v omega + sigma a_rx)/l = 0
    x_eq = ca.vertcat(X, Y, psi, phi, 0, vx, vy, sigma)
    roll_residual = implicit(x_eq, ca.vertcat(omega0, 0, 0), ca.vertcat(0, ax, ay), p)[0][0]
    F = -roll_residual / (h_b * ca.cos(phi))  # normalized as (2.54): m/s^2
    dF_dphi = ca.jacobian(F, phi)
    wr = ca.vertcat(w, ref)
    N = ca.vertcat(N_w, N_ref)
    L1 = -ca.jtimes(F, wr, N) / dF_dphi  # (2.59): d phi_e/dt along N_ext
    L2 = ca.jtimes(L1, wr, N) + ca.jacobian(L1, phi) * L1  # App. C (C.3), by AD
    equilibrium = ca.Function("eic_equilibrium", [phi, w, ref], [F, dF_dphi, L1, L2], ["phi", "w", "ref"],
                              ["F", "dF_dphi", "L1", "L2"])

    # Roll acceleration of the model for given body accelerations and yaw acceleration u_psi.
    x = ca.SX.sym("x", 8)
    a_in = ca.SX.sym("a", 2)
    u_psi = ca.SX.sym("u_psi")
    ddphi = ca.SX.sym("ddphi")
    vx_s, sig_s = x[5], x[7]
    omega = (l * u_psi - sig_s * a_in[0]) / vx_s
    res = implicit(x, ca.vertcat(omega, 0, 0), ca.vertcat(ddphi, a_in), p)[0][0]
    # The roll row is affine in ddphi (coefficient h_b^2 + I_xx/m).
    coef = ca.jacobian(res, ddphi)
    phi_ddot = ddphi - res / coef
    phi_ddot = ca.substitute(phi_ddot, ddphi, 0)
    roll = ca.Function("eic_roll", [x, a_in, u_psi], [phi_ddot, ca.jacobian(phi_ddot, u_psi)],
                       ["x", "a", "u_psi"], ["phi_ddot", "dphi_ddot_du_psi"])
    return EICSymbolic(external, equilibrium, roll)


class EICTracking:
    """EIC trajectory tracking (§2.5) as a `Controller`.

    Parameters
    ----------
    model : Model
        Prediction model, a `singletrack.models.motorcycle` (piecewise or smooth tires).
    reference : trajectory
        C^4 time-parameterized reference with ``evaluate(t, order=4) -> (5, 2)`` (``singletrack.ocp.paths``).
    gains : EICGains, optional
    limits : EICLimits, optional
    p : array_like, optional
        Parameters of the prediction model (default: the model's).
    use_measured_acceleration : bool
        Feed the measured body accelerations ``dv_rx, dv_ry`` back as the external state ``X''`` (the
        §2.6.3 sensor set measures them); False uses the controller's own acceleration states.
    """

    def __init__(self, model: Model, reference, gains: EICGains | None = None, limits: EICLimits | None = None,
                 p=None, *, use_measured_acceleration: bool = True) -> None:
        require_c4(reference, "EICTracking")
        self.model = model
        self.reference = reference
        self.gains = gains or EICGains()
        self.limits = limits or EICLimits()
        self.p = np.asarray(model.p_default if p is None else p, dtype=float)
        if self.p.shape != (model.n_p,):
            raise ConfigError(f"EICTracking: p has shape {self.p.shape}, expected ({model.n_p},)")
        self.use_measured_acceleration = use_measured_acceleration
        self.sym = eic_symbolic(model, self.p, self.gains)
        self._implicit = motorcycle_info(model, "EICTracking").implicit
        # Longitudinal tire forces and their slip derivatives (AD), for inverting the tire law.
        xs, accs, ps = ca.SX.sym("x", model.nx), ca.SX.sym("acc", 3), ca.SX.sym("p", model.n_p)
        omega, slips = ca.SX.sym("omega_sigma"), ca.SX.sym("slips", 2)
        F_long = self._implicit(xs, ca.vertcat(omega, slips), accs, ps)[1][[0, 2]]
        self._long_forces = ca.Function("long_forces", [xs, ca.vertcat(omega, slips), accs, ps],
                                        [F_long, ca.jacobian(F_long, slips)])
        self._ix = {n: i for i, n in enumerate(model.state_names)}
        self._l = float(self.p[model.p.index("l")])
        self._t_prev: float | None = None
        self.a_cmd = np.zeros(2)
        self.phi_e_hat = 0.0
        self._slips = np.zeros(2)

    # ------------------------------------------------------------------ helpers
    def _w(self, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        ix = self._ix
        v = max(x[ix["v_rx"]], self.limits.v_min)
        r = x[ix["sigma"]] * v / self._l
        return np.array([x[ix["X"]], x[ix["Y"]], x[ix["psi"]], r, v, x[ix["v_ry"]], a[0], a[1]])

    def _reference(self, t: float) -> np.ndarray:
        d = np.asarray(self.reference.evaluate(t, 4), dtype=float)
        return np.concatenate([d[:, 0], d[:, 1]])

    def _solve_equilibrium(self, phi0: float, w: np.ndarray, ref: np.ndarray) -> float:
        phi = phi0
        for _ in range(50):
            F, dF, _, _ = (float(v) for v in self.sym.equilibrium(phi, w, ref))
            step = -F / dF
            phi += float(np.clip(step, -0.2, 0.2))
            if abs(step) < 1e-13:
                break
        return phi

    def reset(self, t0: float, x0: np.ndarray) -> None:
        x0 = np.asarray(x0, dtype=float)
        self._t_prev = None
        self.a_cmd = np.zeros(2)
        self._slips = np.zeros(2)
        w = self._w(x0, self.a_cmd)
        self.phi_e_hat = self._solve_equilibrium(float(x0[self._ix["phi_b"]]), w, self._reference(t0))

    # ------------------------------------------------------------------ (2.42), Remarks 2.3-2.4
    def realize(self, x: np.ndarray, omega_sigma: float, a_target: np.ndarray) -> tuple[np.ndarray, dict]:
        """Slips ``(lambda_fs, lambda_rs)`` that give the body accelerations ``a_target`` (2.42).

        Returns the slips and a dict of diagnostics (clips, the lateral-row weight).
        """
        lim = self.limits
        u = np.array([omega_sigma, self._slips[0], self._slips[1]])
        # Roll row: no tire force enters it, so phi_ddot follows from the target accelerations.
        res, _, _, M, b, JF = (np.array(v) for v in self._implicit(x, u, np.r_[0.0, a_target], self.p))
        b = b.ravel()
        ddphi = -(b[0] + M[0, 1] * a_target[0] + M[0, 2] * a_target[1]) / M[0, 0]
        acc = np.r_[ddphi, a_target]
        info = {"clip_front_traction": False, "clip_lambda_fs": False, "clip_lambda_rs": False}
        lam = self._slips.copy()
        for _ in range(3):  # coupled tires: lateral forces depend on the slips
            u = np.array([omega_sigma, lam[0], lam[1]])
            _, F, _, M, b, JF = (np.array(v) for v in self._implicit(x, u, acc, self.p))
            F, b = F.ravel(), b.ravel()
            rhs = -(M @ acc + b)[1:] - JF[1:, [1, 3]] @ F[[1, 3]]
            g00, g01, g10 = JF[1, 0], JF[1, 2], JF[2, 0]
            # Remark 2.3 split of the longitudinal row: traction from the rear; braking front first.
            F_rear_only = rhs[0] / g01
            if F_rear_only >= 0:
                F_front_split = 0.0
            else:
                cap = self._front_capacity(x, u, acc)
                F_front_split = max(rhs[0] / g00, -cap)
            eps = (self.gains.sigma_blend / self.model.p_default[self.model.p.index("m")]) ** 2
            F_front = (g10 * rhs[1] + eps * F_front_split) / (g10**2 + eps)
            if F_front > 0:  # the front tire only brakes (Remark 2.3)
                F_front = 0.0
                info["clip_front_traction"] = True
            F_rear = (rhs[0] - g00 * F_front) / g01
            lam = self._invert_slips(x, u, acc, np.array([F_front, F_rear]), lam)
        u_lim, clipped = lim.actuator.clip(EIC_INPUTS, [omega_sigma, lam[0], lam[1]])
        lam_f, lam_r = float(u_lim[1]), float(u_lim[2])
        info["clip_lambda_fs"] = bool(clipped[1])
        info["clip_lambda_rs"] = bool(clipped[2])
        info["lateral_row_weight"] = float(g10**2 / (g10**2 + eps)) if abs(g10) > 0 else 0.0
        info["phi_ddot_target"] = float(ddphi)
        self._slips = np.array([lam_f, lam_r])
        return self._slips.copy(), info

    def _front_capacity(self, x, u, acc) -> float:
        """Braking force of the front tire at its peak slip, N (>= 0)."""
        u_peak = np.array([u[0], self.limits.actuator["lambda_fs"][1], u[2]])
        F = np.array(self._implicit(x, u_peak, acc, self.p)[1]).ravel()
        return max(-F[0], 0.0)

    def _invert_slips(self, x, u, acc, F_target, lam0):
        """Newton on the tire law for (lambda_fs, lambda_rs) with (F_fx, F_rx) = F_target (monotone branch).

        The two forces depend each on its own slip only, so the Jacobian is diagonal; a flat law
        (beyond the peak) gets a small negative slope so that Newton moves back toward the peak.
        """
        lim = 1.5 * np.array([self.limits.actuator.scale(n) for n in EIC_INPUTS[1:]])
        lam = np.clip(lam0, -lim, lim)
        for _ in range(6):
            F, J = self._long_forces(x, np.array([u[0], lam[0], lam[1]]), acc, self.p)
            F, d = np.array(F).ravel(), np.diag(np.array(J))
            d = np.where(np.abs(d) > 1e-6, d, -1e-6)
            step = (F_target - F) / d
            lam = np.clip(lam + step, -lim, lim)
            if np.abs(step).max() < 1e-12:
                break
        return lam

    # ------------------------------------------------------------------ the control law
    def step(self, t: float, y) -> tuple[np.ndarray, dict]:
        x = np.asarray(y, dtype=float)
        lim, g = self.limits, self.gains
        dt = 0.0 if self._t_prev is None else float(t - self._t_prev)
        self._t_prev = float(t)
        if self.use_measured_acceleration and hasattr(y, "outputs") and "dv_rx" in y.outputs:
            a = np.array([y["dv_rx"], y["dv_ry"]])
        else:
            a = self.a_cmd.copy()
        w = self._w(x, a)
        ref = self._reference(t)
        u_r, _, _, _ = (np.array(v).ravel() for v in self.sym.external(w, ref))
        F, dF, L1, L2 = (float(v) for v in self.sym.equilibrium(self.phi_e_hat, w, ref))
        a1, a2 = g.a
        ix = self._ix
        phi, dphi = x[ix["phi_b"]], x[ix["dphi_b"]]
        v_target = L2 - a1 * (phi - self.phi_e_hat) - a2 * (dphi - L1)  # (2.56b)
        # Internal feedback linearization (2.56a)-(2.57): solve phi_ddot(u_psi) = v_target (Newton; the
        # roll row is affine in u_psi but for the small J_s omega^2 term).
        x_eval = x.copy()
        x_eval[ix["v_rx"]] = w[4]
        a_next = a + 0.5 * dt * u_r if dt > 0 else a
        u_psi = 0.0
        for _ in range(3):
            pdd, dpdd = (float(v) for v in self.sym.roll(x_eval, a_next, u_psi))
            u_psi -= (pdd - v_target) / dpdd
        sigma = x[ix["sigma"]]
        omega = (self._l * u_psi - sigma * a_next[0]) / w[4]
        # The slips of the last period are within their limits; only omega_sigma's clip is read here.
        u_lim, clipped = lim.actuator.clip(EIC_INPUTS, [omega, self._slips[0], self._slips[1]])
        omega, clip_omega = float(u_lim[0]), bool(clipped[0])
        clip_sigma = (sigma >= lim.sigma_max and omega > 0) or (sigma <= -lim.sigma_max and omega < 0)
        if clip_sigma:
            omega = 0.0
        # Realize the accelerations over the next period: midpoint of the commanded ramp (2.42).
        a_target = a + 0.5 * max(dt, 0.0) * u_r if dt > 0 else a + 0.0 * u_r
        slips, rinfo = self.realize(x_eval, omega, a_target)
        self.a_cmd = a + (dt if dt > 0 else 0.0) * u_r
        # Dynamic inverter (2.60), integrated over the period with the external state frozen (RK4, 4 substeps).
        if dt > 0:
            def rate(ph):
                Fv, _, L1v, _ = (float(v) for v in self.sym.equilibrium(ph, w, ref))
                return -g.inverter_gain * Fv + L1v
            self.phi_e_hat = rk4(rate, self.phi_e_hat, dt, substeps=4)
        d = ref.reshape(2, 5)
        info = {
            "phi_e_hat": self.phi_e_hat,
            "F_phi_e_hat": F,
            "u_psi": u_psi,
            "u_rx": float(u_r[0]),
            "u_ry": float(u_r[1]),
            "a_rx_cmd": float(a_target[0]),
            "a_ry_cmd": float(a_target[1]),
            "X_ref": float(d[0, 0]),
            "Y_ref": float(d[1, 0]),
            "position_error": float(math.hypot(x[ix["X"]] - d[0, 0], x[ix["Y"]] - d[1, 0])),
            "clip_omega_sigma": bool(clip_omega),
            "clip_sigma": bool(clip_sigma),
            **rinfo,
        }
        return np.array([omega, slips[0], slips[1]]), info
