"""Synthetic rider-bicycle rides with known truth and the Ch.5 sensor set (Sec. 5.2, 5.7).

The measured rides of Ch.5 are not available, so the estimator is validated on rides whose
truth is known. A ride is a prescribed smooth motion of the bicycle (path, speed, roll) and
of the rider's trunk (``phi_h, theta, phi``); the sensor signals follow from it:

* gyroscopes (5.1)-(5.2) with constant offsets ``c_h, c_b``, the random-walk bias ``b`` (5.15)
  on the rider gyro only, and white noise (5.14);
* accelerometers, the exact specific force at each IMU (`accel_bicycle`, `accel_rider`);
* the driving torques ``tau_h`` by inverse dynamics (5.9) of the prescribed motion, turned
  into JR3 seat forces/torques through the exact inverses of (5.10)-(5.12), three load cells
  (CoP), handlebar forces and an encoder speed.

Scenarios (Sec. 5.2, 5.7): ``"indoor-circle"``, a counter-clockwise circle of radius
2.5 m at about 8 km/h with the trunk leaning into the turn (mean ``phi_h`` about -20 deg,
Fig. 5.6); ``"outdoor"``, a free ride on a figure-of-eight (Lissajous 1:2) filling
46 m x 36 m of the 50 m x 40 m area, speed 2.3-6.0 m/s (at most 22 km/h). Styles ``"mild"``
and ``"aggressive"`` set the amplitude and bandwidth of the trunk motion.

Noise levels (:class:`NoiseLevels`) are not in the text; each is justified from a typical
datasheet there. What the synthetic truth does *not* contain is stated in
:func:`synthetic_ride` (the seat lateral force follows the text's own model (5.13)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Literal

import casadi as ca
import numpy as np
import xarray as xr

from singletrack._validate import integer, nonnegative, one_of, positive
from singletrack.errors import ConfigError
from singletrack.models import rider_ch5 as rc

__all__ = ["NoiseLevels", "RideOptions", "SCENARIOS", "STYLES", "synthetic_ride", "ride_truth_function"]

SCENARIOS = ("indoor-circle", "outdoor")
STYLES = ("mild", "aggressive")
_D = math.pi / 180.0


@dataclass(frozen=True)
class NoiseLevels:
    """Sensor noise (standard deviations per 50 Hz sample unless stated), SI units.

    Attributes
    ----------
    gyro : float
        White gyro noise, rad/s. 0.1 deg/s: "total RMS noise 0.1 deg/s" of a consumer
        MEMS gyro (InvenSense MPU-9250 datasheet, 0.01 deg/s/sqrt(Hz) at ~92 Hz bandwidth).
    gyro_offset : float
        Half-range of the uniform constant offsets ``c_h, c_b``, rad/s. 1 deg/s, after the
        turn-on calibration; the text measures them and removes them (Sec. 5.6).
    accel : float
        Accelerometer noise, m/s^2. 0.05 m/s^2: 300 ug/sqrt(Hz) (MPU-9250) over 25 Hz is
        0.015 m/s^2, tripled for the vibration of the frame and the trunk.
    speed : float
        Encoder speed noise, m/s (quantization of a 32-count wheel encoder at 50 Hz).
    force : float
        JR3 force noise per axis, N. 1 N: ~0.1 % of a 1000 N full scale (JR3 quotes
        0.025 % resolution; the margin is for seat vibration).
    torque : float
        JR3 torque noise per axis, N m. 0.1 N m (same 0.1 % of 100 N m).
    load_cell : float
        Seat load-cell noise, N. 1 N (0.1 % of a 1 kN button cell).
    handlebar : float
        Handlebar strain-gauge force noise, N. 2 N (bridge drift and arm vibration).
    """

    gyro: float = 0.1 * _D
    gyro_offset: float = 1.0 * _D
    accel: float = 0.05
    speed: float = 0.05
    force: float = 1.0
    torque: float = 0.1
    load_cell: float = 1.0
    handlebar: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            nonnegative(f"NoiseLevels.{f.name}", getattr(self, f.name))

    def scaled(self, k: float, names: tuple[str, ...]) -> NoiseLevels:
        """Copy with the named levels multiplied by ``k``."""
        return replace(self, **{n: getattr(self, n) * k for n in names})

    @classmethod
    def for_scenario(cls, scenario: str) -> NoiseLevels:
        """Indoor levels; outdoor triples the vibration-driven ones (brick pavement, Sec. 5.2)."""
        base = cls()
        if scenario == "outdoor":
            return base.scaled(3.0, ("accel", "force", "torque", "load_cell", "handlebar", "gyro"))
        return base


@dataclass(frozen=True)
class RideOptions:
    """Shape of a synthetic ride.

    Attributes
    ----------
    duration : float
        Ride length, s (Sec. 5.7: about 2 minutes).
    rate : float
        Sampling frequency, Hz (50 Hz, Sec. 5.2).
    radius : float
        Indoor circle radius, m (about 2.5 m, Sec. 5.2).
    v_indoor : float
        Mean indoor speed, m/s (8 km/h: a 2.5 m circle at ~2 m/s^2 lateral acceleration).
    v_max : float
        Outdoor top speed, m/s (22 km/h, Sec. 5.7).
    area : (float, float)
        Outdoor area, m (50 x 40, Sec. 5.2); the path fills 92 % / 90 % of it.
    theta0 : float
        Mean trunk angle ``theta`` from the horizontal, rad (55 deg: a mountain-bike posture).
        With the X-Y-X angles, level shoulders (5.17) need the spin ``tan(phi) = -tan(phi_h) /
        cos(theta)``, so a more upright trunk needs more spin for the same roll.
    lean_gain_trunk, lean_gain_bike : float
        ``phi_h`` and ``phi_b`` as multiples of the balanced lean ``atan(v psidot / g)``; the
        rider leans into the turn more than the bicycle (mean ``phi_h`` ~ -20 deg indoor).
    unmodeled_torque : float
        Amplitude (N m) of a trunk torque that (5.9) does not contain, added to both seat
        moments: pedalling at a 72 rpm cadence (1.2 Hz and its harmonic) and arm action
        (Sec. 5.8 names both as error sources). 0 (default) keeps the truth inside the model.
    seat_lateral : {"model", "newton"}
        Lateral seat force: ``R_z tan(phi_b)``, the text's model (5.13) (default), or the
        trunk's Newton force ``m_h (g - a_H)`` in the bicycle frame, which in a balanced turn
        lies close to the bicycle plane, so that (5.13) is biased.
    """

    duration: float = 120.0
    rate: float = 50.0
    radius: float = 2.5
    v_indoor: float = 2.2
    v_max: float = 22.0 / 3.6
    area: tuple[float, float] = (50.0, 40.0)
    theta0: float = 55.0 * _D
    lean_gain_trunk: float = 1.8
    lean_gain_bike: float = 0.8
    unmodeled_torque: float = 0.0
    seat_lateral: Literal["model", "newton"] = "model"

    def __post_init__(self) -> None:
        nonnegative("RideOptions.unmodeled_torque", self.unmodeled_torque, unit="N m")
        one_of("RideOptions.seat_lateral", self.seat_lateral, ("model", "newton"))
        for name in ("duration", "rate", "radius", "v_indoor", "v_max"):
            positive(f"RideOptions.{name}", getattr(self, name))
        if not (0 < self.theta0 < math.pi):
            raise ConfigError(f"RideOptions.theta0 = {self.theta0!r}; accepted: (0, pi) rad")


# Trunk / bicycle motion per style: (amplitude rad, band Hz) of the sum of sinusoids.
_STYLE = {
    "mild": {"phi_h": (4 * _D, (0.05, 0.4)), "theta": (3 * _D, (0.05, 0.4)), "phi": (1 * _D, (0.05, 0.3)),
             "phi_b": (0.5 * _D, (0.1, 0.5)), "cop": 0.004},
    "aggressive": {"phi_h": (12 * _D, (0.1, 0.8)), "theta": (8 * _D, (0.1, 0.8)), "phi": (3 * _D, (0.1, 0.6)),
                   "phi_b": (1.0 * _D, (0.2, 0.8)), "cop": 0.008},
}


def _check(scenario: str, style: str) -> None:
    one_of("scenario", scenario, SCENARIOS)
    one_of("style", style, STYLES)


def _sines(t, rng, amp, band, n=4):
    """Sum of ``n`` sinusoids in ``band`` (Hz) with random phases; RMS ~ ``amp / sqrt(2)``."""
    f = rng.uniform(band[0], band[1], n)
    ph = rng.uniform(0, 2 * math.pi, n)
    a = amp / math.sqrt(n) * rng.uniform(0.6, 1.4, n)
    return sum(float(a[i]) * ca.sin(2 * math.pi * float(f[i]) * t + float(ph[i])) for i in range(n))


def ride_truth_function(scenario: str, style: str, rng: np.random.Generator,
                        options: RideOptions | None = None, g: float = 9.8) -> ca.Function:
    """Truth of one ride as a CasADi function of time.

    Returns
    -------
    casadi.Function
        ``T(t) -> (q (5), dq (5), ddq (5), v, dv, XY (2))`` with ``q = [phi_h, theta, phi,
        phi_b, psi]``; derivatives by AD of the time expressions (exact).
    """
    _check(scenario, style)
    o = options or RideOptions()
    st = _STYLE[style]
    t = ca.SX.sym("t")
    if scenario == "indoor-circle":
        dvel, wv, ph = 0.3, 2 * math.pi / 20.0, float(rng.uniform(0, 2 * math.pi))
        # Arc angle with speed v = v0 + dv sin(wv t + ph); counter-clockwise (left, psidot < 0).
        vartheta = (o.v_indoor * t - dvel / wv * ca.cos(wv * t + ph)) / o.radius
        psi = -vartheta
        X, Y = o.radius * ca.sin(vartheta), -o.radius * (1 - ca.cos(vartheta))
    else:
        A, B = 0.46 * o.area[0], 0.45 * o.area[1]
        vmax_nominal = math.sqrt(A**2 + 4 * B**2)  # |dP/du| at u = 0
        w2 = 2 * math.pi / 45.0
        w = 0.9 * o.v_max / vmax_nominal
        eps = 0.1 * o.v_max / vmax_nominal / w2
        uu = w * t + eps * ca.sin(w2 * t + float(rng.uniform(0, 2 * math.pi))) + float(rng.uniform(0, 2 * math.pi))
        X, Y = A * ca.sin(uu), B * ca.sin(2 * uu)
        psi = ca.atan2(ca.jacobian(Y, t), ca.jacobian(X, t))
    dX, dY = ca.jacobian(X, t), ca.jacobian(Y, t)
    v = ca.sqrt(dX**2 + dY**2)
    dpsi = ca.jacobian(psi, t)
    lean = ca.atan(v * dpsi / g)
    phi_b = o.lean_gain_bike * lean + _sines(t, rng, *st["phi_b"])
    phi_h = o.lean_gain_trunk * lean + _sines(t, rng, *st["phi_h"])
    theta = o.theta0 + _sines(t, rng, *st["theta"])
    # Level shoulders (5.17) up to a small deviation: s_c = 0 <=> tan(phi) = -s_phi_h / (c_phi_h c_theta).
    phi = ca.atan2(-ca.sin(phi_h), ca.cos(phi_h) * ca.cos(theta)) + _sines(t, rng, *st["phi"])
    q = ca.vertcat(phi_h, theta, phi, phi_b, psi)
    dq = ca.jacobian(q, t)
    ddq = ca.jacobian(dq, t)
    dv = ca.jacobian(v, t)
    return ca.Function("ride_truth", [t], [q, dq, ddq, v, dv, ca.vertcat(X, Y)],
                       ["t"], ["q", "dq", "ddq", "v", "dv", "XY"])


def _sensor_function() -> ca.Function:
    s = rc.kinematic_symbols()
    P = rc._p(s.p)
    w_b = rc.gyro_bicycle(s.q[3], s.dq[3], s.dq[4], s.p)
    w_h = rc.gyro_rider(s.q[0:3], s.dq[0:3], s.dq[4])
    a_b = rc.accel_bicycle(s)
    a_h = rc.accel_rider(s)
    tau = rc.trunk_dynamics(s)
    # Force of the trunk on the seat, in S_t (bicycle orientation): m_h (g - a_H).
    r_H = rc.seat_position(s) + P["h_h"] * rc.trunk_axis(s.q)
    a_H = rc._point_acceleration_R(r_H, s)
    R_h = rc.Rx(s.q[3]).T @ (P["m_h"] * (rc._g_R(s.p) - a_H))
    return ca.Function("ride_sensors", [s.q, s.dq, s.ddq, s.v, s.dv, s.p], [w_h, w_b, a_h, a_b, tau, R_h],
                       ["q", "dq", "ddq", "v", "dv", "p"], ["w_h", "w_b", "a_h", "a_b", "tau", "R_h"])


def synthetic_ride(scenario: str, style: str, seed: int = 0, *, params: rc.Ch5Params | None = None,
                   noise: NoiseLevels | None = None, options: RideOptions | None = None) -> xr.Dataset:
    """One synthetic ride: truth and 50 Hz measurements.

    Parameters
    ----------
    scenario : {"indoor-circle", "outdoor"}
    style : {"mild", "aggressive"}
    seed : int
        Seeds the motion (phases, frequencies) and every noise draw.
    params : Ch5Params, optional
        Defaults to :func:`~singletrack.models.rider_ch5.ch5_params`.
    noise : NoiseLevels, optional
        Defaults to :meth:`NoiseLevels.for_scenario`.
    options : RideOptions, optional

    Returns
    -------
    xarray.Dataset
        On ``time`` (N = duration * rate + 1 samples, s). Truth: ``phi_h, theta, phi, phi_b,
        psi`` (rad), their rates ``d*`` and accelerations ``dd*``, ``v_b, dv_b, X, Y``, the
        torques ``tau_phi_h, tau_theta`` (N m), the rider-gyro bias ``b_x, b_y, b_z`` (rad/s),
        ``s_c`` (5.17). Measurements: ``w_h`` and ``w_b`` (``axis`` x, y, z; rad/s, offsets,
        bias and noise included), ``a_h, a_b`` (m/s^2), ``v_meas`` (m/s), JR3 ``F_s`` (N) and
        ``T_s`` (N m), load cells ``P`` (``cell`` 1-3, N), handlebar ``F_hx, F_hz`` (N).
        Attributes: the offsets ``c_h, c_b`` (rad/s, known to the estimator as in Sec. 5.6),
        the noise levels and the scenario/style/seed.

    Notes
    -----
    Model content of the truth. The torques obey (5.9) exactly; the seat and handlebar
    sensors are synthesized through the exact inverses of (5.10)-(5.12), so (5.11)-(5.12)
    return the true torques plus sensor noise. By default the lateral seat force is
    ``R_z tan(phi_b)``, the text's own model (5.13): for a real balanced rider in a steady turn
    the resultant seat force lies close to the bicycle plane, and (5.13) reads nearly zero roll
    (``RideOptions(seat_lateral="newton")`` shows it). Not modelled by default: arm dynamics
    and pedalling (``RideOptions.unmodeled_torque`` adds them), trunk flexibility, sensor
    misalignment, ground-truth error (Sec. 5.8). The remaining model mismatch of the EKF is
    the text's ``phi_b'' = 0`` in (5.7)-(5.8) and the deviation from level shoulders (5.17).
    """
    _check(scenario, style)
    integer("seed", seed, minimum=0)
    params = params or rc.ch5_params()
    noise = noise or NoiseLevels.for_scenario(scenario)
    o = options or RideOptions()
    rng = np.random.default_rng([int(seed), SCENARIOS.index(scenario), STYLES.index(style)])
    truth = ride_truth_function(scenario, style, rng, o, g=params.g)
    n = int(round(o.duration * o.rate)) + 1
    dt = 1.0 / o.rate
    t = np.arange(n) * dt
    tm = truth.map(n)(t[None, :])
    q, dq, ddq, v, dv, XY = (np.array(a) for a in tm)
    pv = params.vector()
    sens = _sensor_function().map(n)(q, dq, ddq, v, dv, np.repeat(pv[:, None], n, 1))
    w_h, w_b, a_h, a_b, tau, R_h = (np.array(a).T for a in sens)
    q, dq, ddq = q.T, dq.T, ddq.T
    v, dv = v.ravel(), dv.ravel()

    # Gyro noise model (5.14)-(5.15): constant offsets, random-walk bias on the rider gyro.
    a = params.assumptions
    c_h = rng.uniform(-noise.gyro_offset, noise.gyro_offset, 3)
    c_b = rng.uniform(-noise.gyro_offset, noise.gyro_offset, 3)
    b = np.empty((n, 3))
    b[0] = rng.normal(0.0, a.sigma_b, 3)  # stationary start
    gain = math.sqrt(2 * o.rate * a.sigma_b**2 / a.tau_b)
    wn = rng.normal(size=(n - 1, 3))
    for k in range(n - 1):  # Euler step of (5.15) with unit-variance w per sample
        b[k + 1] = b[k] + dt * (-b[k] / a.tau_b + gain * wn[k])
    w_h_m = w_h + c_h + b + rng.normal(0.0, noise.gyro, (n, 3))
    w_b_m = w_b + c_b + rng.normal(0.0, noise.gyro, (n, 3))
    a_h_m = a_h + rng.normal(0.0, noise.accel, (n, 3))
    a_b_m = a_b + rng.normal(0.0, noise.accel, (n, 3))
    v_m = v + rng.normal(0.0, noise.speed, n)

    # Seat and handlebar (5.10)-(5.13).
    st = _STYLE[style]
    tt = ca.SX.sym("t")
    slow = ca.Function("slow", [tt], [ca.vertcat(_sines(tt, rng, 1.0, (0.05, 0.5)), _sines(tt, rng, 1.0, (0.05, 0.5)),
                                               _sines(tt, rng, 1.0, (0.1, 1.0)), _sines(tt, rng, 1.0, (0.1, 1.0)),
                                               _sines(tt, rng, 1.0, (0.1, 1.0)))]).map(n)
    sl = np.array(slow(t[None, :])).T
    R_z = R_h[:, 2]
    R_y = R_z * np.tan(q[:, 3]) if o.seat_lateral == "model" else R_h[:, 1]
    R_seat = np.stack([R_h[:, 0], R_y, R_z], -1)
    x_C = a.x_V - 0.1 * (q[:, 1] - o.theta0) + st["cop"] * sl[:, 0]
    y_C = a.y_V + 0.03 * (q[:, 0] - q[:, 3]) + st["cop"] * sl[:, 1]
    F_hx = 15.0 + 8.0 * sl[:, 2]
    F_hz = 40.0 + 10.0 * sl[:, 3]
    M_z = 0.5 * sl[:, 4]
    tau_c = tau[:, 1] * np.cos(q[:, 3] - q[:, 0])
    # Unmodelled trunk torque (not in (5.9)); random numbers are drawn only when it is enabled,
    # so the default rides do not depend on this option.
    ped = np.zeros((n, 2))
    if o.unmodeled_torque > 0:
        fc = 1.2
        ph = rng.uniform(0, 2 * math.pi, 4)
        for j in range(2):
            ped[:, j] = o.unmodeled_torque * (0.8 * np.sin(2 * math.pi * fc * t + ph[2 * j])
                                              + 0.4 * np.sin(4 * math.pi * fc * t + ph[2 * j + 1]))
    M_x, M_y = rc.seat_moments_from_torques(tau[:, 0] + ped[:, 0], tau_c + ped[:, 1], R_z, x_C, y_C, F_hx, F_hz,
                                            params)
    F_s, T_s = rc.sensor_from_seat_wrench(R_seat, np.stack([M_x, M_y, M_z], -1), x_C, y_C, params)
    P = rc.load_cells_from_cop(x_C, y_C, R_z, params)
    F_s = F_s + rng.normal(0.0, noise.force, (n, 3))
    T_s = T_s + rng.normal(0.0, noise.torque, (n, 3))
    P = P + rng.normal(0.0, noise.load_cell, (n, 3))
    F_hx_m = F_hx + rng.normal(0.0, noise.handlebar, n)
    F_hz_m = F_hz + rng.normal(0.0, noise.handlebar, n)

    names = ("phi_h", "theta", "phi", "phi_b", "psi")
    data = {}
    for i, nm in enumerate(names):
        data[nm] = ("time", q[:, i], {"units": "rad", "kind": "truth"})
        data["d" + nm] = ("time", dq[:, i], {"units": "rad/s", "kind": "truth"})
        data["dd" + nm] = ("time", ddq[:, i], {"units": "rad/s^2", "kind": "truth"})
    data["psi"] = ("time", np.unwrap(q[:, 4]), {"units": "rad", "kind": "truth"})
    data.update({
        "v_b": ("time", v, {"units": "m/s", "kind": "truth"}),
        "dv_b": ("time", dv, {"units": "m/s^2", "kind": "truth"}),
        "X": ("time", XY[0], {"units": "m", "kind": "truth"}),
        "Y": ("time", XY[1], {"units": "m", "kind": "truth"}),
        "tau_phi_h": ("time", tau[:, 0], {"units": "N m", "kind": "truth", "equation": "(5.9)"}),
        "tau_theta": ("time", tau[:, 1], {"units": "N m", "kind": "truth", "equation": "(5.9)"}),
        "s_c": ("time", np.sin(q[:, 0]) * np.cos(q[:, 2]) + np.cos(q[:, 0]) * np.cos(q[:, 1]) * np.sin(q[:, 2]),
                {"units": "1", "kind": "truth", "equation": "(5.17)"}),
        "b_x": ("time", b[:, 0], {"units": "rad/s", "kind": "truth", "equation": "(5.15)"}),
        "b_y": ("time", b[:, 1], {"units": "rad/s", "kind": "truth", "equation": "(5.15)"}),
        "b_z": ("time", b[:, 2], {"units": "rad/s", "kind": "truth", "equation": "(5.15)"}),
        "w_h": (("time", "axis"), w_h_m, {"units": "rad/s", "kind": "measurement", "equation": "(5.2), (5.14)"}),
        "w_b": (("time", "axis"), w_b_m, {"units": "rad/s", "kind": "measurement", "equation": "(5.1), (5.14)"}),
        "a_h": (("time", "axis"), a_h_m, {"units": "m/s^2", "kind": "measurement"}),
        "a_b": (("time", "axis"), a_b_m, {"units": "m/s^2", "kind": "measurement", "equation": "(5.5)"}),
        "v_meas": ("time", v_m, {"units": "m/s", "kind": "measurement"}),
        "F_s": (("time", "axis"), F_s, {"units": "N", "kind": "measurement", "equation": "(5.10)"}),
        "T_s": (("time", "axis"), T_s, {"units": "N m", "kind": "measurement", "equation": "(5.10)"}),
        "P": (("time", "cell"), P, {"units": "N", "kind": "measurement"}),
        "F_hx": ("time", F_hx_m, {"units": "N", "kind": "measurement", "equation": "(5.12)"}),
        "F_hz": ("time", F_hz_m, {"units": "N", "kind": "measurement", "equation": "(5.12)"}),
    })
    ds = xr.Dataset(data, coords={"time": ("time", t, {"units": "s"}), "axis": ["x", "y", "z"],
                                  "cell": [1, 2, 3]})
    ds.attrs.update({
        "scenario": scenario, "style": style, "seed": int(seed), "rate_hz": o.rate,
        "c_h": c_h.tolist(), "c_b": c_b.tolist(),
        **{f"noise_{f.name}": getattr(noise, f.name) for f in fields(noise)},
    })
    return ds
