"""The seven parameter sets of Zhang (2014), one frozen dataclass per table.

Every field is declared once, with :func:`~singletrack.models.params.schema.param`
(SI unit, accepted range, meaning); the ``Attributes`` section of each class
docstring is generated from those declarations. Values live in the TOML files
of ``params/`` and are read by :mod:`singletrack.models.params.loader`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from singletrack.models.params.schema import ParamSet, Relation, param

__all__ = [
    "MotorcycleParams",
    "CoupledTireParams",
    "BikebotParams",
    "PSECRParams",
    "BeamSpringParams",
    "RiderSensingParams",
    "RiderBicycleParams",
]

_INF = math.inf
_HALF_PI = math.pi / 2


def _l_b_below_l() -> Relation:
    return Relation("l_b < l", ("l_b", "l"), lambda p: p.l_b < p.l)


def _layer_inside_radius() -> Relation:
    return Relation("2 h < R_o", ("h", "R_o"), lambda p: 2.0 * p.h < p.R_o)


# -- Table 2.1 ------------------------------------------------------------------
def _inertia_realizable(p: MotorcycleParams) -> bool:
    # Rear-frame inertia about B with I_xy = I_yz = 0 (lateral symmetry). A rigid
    # body needs a positive-definite tensor whose principal moments obey the
    # triangle inequality (each is at most the sum of the other two).
    tensor = np.array([[p.I_xx, 0.0, -p.I_xz], [0.0, p.I_yy, 0.0], [-p.I_xz, 0.0, p.I_zz]])
    eig = np.linalg.eigvalsh(tensor)
    tol = 1e-12 * float(eig.max())
    return bool(eig.min() > 0.0 and eig[2] <= eig[0] + eig[1] + tol)


@dataclass(frozen=True)
class MotorcycleParams(ParamSet):
    """Racing-motorcycle parameters of Ch.2 (Table 2.1 plus documented assumptions).

    All values SI, angles in rad. Body axes follow SAE (x forward, y right,
    z down). See ``params/table_2_1_motorcycle.toml`` for the source and the
    note of every value; in particular the cornering and camber stiffnesses
    are swapped with respect to the printed table, and ``lambda_gm`` is an
    angle whose ratio :attr:`lambda_gm_ratio` enters (2.28)-(2.30).
    """

    _TABLE: ClassVar[str] = "Table 2.1"

    m: float = param("kg", doc="mass of the motorcycle")
    l_b: float = param("m", doc="horizontal distance from the rear contact point C2 to the mass centre B")
    l: float = param("m", doc="wheelbase")
    l_t: float = param("m", 0.0, _INF, open=(False, True), doc="front trail")
    h_b: float = param("m", doc="height of the mass centre B")
    xi: float = param("rad", 0.0, _HALF_PI, display="deg", doc="caster angle")
    R_t: float = param("m", doc="wheel radius")
    lambda_sm: float = param("1", doc="longitudinal slip ratio at peak force")
    lambda_gm: float = param("rad", 0.0, _HALF_PI, display="deg", doc="side-slip angle at peak lateral force")
    mu_m_printed: float = param("1", doc="printed mu_m = 3; not a friction coefficient, unused by the models")
    k_lambda: float = param("N", doc="longitudinal slip stiffness, per unit slip ratio")
    k_gamma: float = param("N/rad", doc="cornering stiffness (printed in the k_phi_b column)")
    k_phi: float = param(
        "N/rad", doc="camber stiffness, dissertation symbol k_{phi_b} (printed in the k_gamma column)"
    )
    F_z_nominal: float = param("N", doc="nominal tire load of the stiffnesses")
    g: float = param("m/s^2", doc="gravitational acceleration")
    I_xx: float = param("kg m^2", doc="rear-frame roll inertia about B, body axes")
    I_yy: float = param("kg m^2", doc="rear-frame pitch inertia about B, body axes")
    I_zz: float = param("kg m^2", doc="rear-frame yaw inertia about B, body axes")
    I_xz: float = param("kg m^2", -_INF, _INF, doc="rear-frame roll-yaw product of inertia about B, body axes")
    J_s: float = param("kg m^2", doc="steering-assembly inertia about the steering axis")
    C_d: float = param(
        "kg/m", 0.0, _INF, open=(False, True), doc="aerodynamic drag coefficient of (2.18), drag = C_d v_rx^2"
    )
    lambda_max: float = param("1", doc="x_max of (2.28) for F_x, slip ratio (from Sec. 2.6.1)")
    alpha_x: float = param("1", 0.0, 1.0, open=False, doc="force fraction alpha of (2.28) left at lambda_max")
    gamma_ratio_max: float = param("1", doc="x_max of (2.28) for F_y, side-slip ratio (from Sec. 2.6.1)")
    alpha_y: float = param("1", 0.0, 1.0, open=False, doc="force fraction alpha of (2.28) left at gamma_ratio_max")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (
        _l_b_below_l(),
        Relation("lambda_sm < lambda_max", ("lambda_sm", "lambda_max"), lambda p: p.lambda_sm < p.lambda_max),
        Relation(
            "tan(lambda_gm) < gamma_ratio_max",
            ("lambda_gm", "gamma_ratio_max"),
            lambda p: math.tan(p.lambda_gm) < p.gamma_ratio_max,
        ),
        Relation(
            "rear-frame inertia positive definite with principal moments obeying the triangle inequality",
            ("I_xx", "I_yy", "I_zz", "I_xz"),
            _inertia_realizable,
        ),
    )

    @property
    def lambda_gm_ratio(self) -> float:
        """Side-slip ratio at peak lateral force, ``tan(lambda_gm)``.

        This is the ``x_m`` of the piecewise law (2.28) for ``F_y`` in (2.30),
        which works in the side-slip ratio ``lambda_gamma = tan(gamma)``.

        Returns
        -------
        float
            Dimensionless; 0.1051 for the printed 6 deg.
        """
        return math.tan(self.lambda_gm)

    @property
    def front_static_load(self) -> float:
        """Static normal load on the front tire, ``m g l_b / l`` (2.31).

        Returns
        -------
        float
            N; 1590.4 N for Table 2.1 with g = 9.81 m/s^2.
        """
        return self.m * self.g * self.l_b / self.l

    @property
    def rear_static_load(self) -> float:
        """Static normal load on the rear tire, ``m g (l - l_b) / l`` (2.31).

        Returns
        -------
        float
            N; 1099.5 N for Table 2.1 with g = 9.81 m/s^2.
        """
        return self.m * self.g * (self.l - self.l_b) / self.l


# -- Sec. 2.6.1 -----------------------------------------------------------------
@dataclass(frozen=True)
class CoupledTireParams(ParamSet):
    """Coupled piecewise-linear tire constants of Sec. 2.6.1, eqs. (2.61)-(2.62).

    ``k_x = k_0x (a_1 lambda_gamma + 1)``, ``lambda_sm = lambda_sm0``;
    ``k_y = k_0y (a_2 lambda_s + 1) / (a_3 lambda_s + 1)``,
    ``lambda_gm = (a_3 lambda_s + 1) lambda_gm0``. All dimensionless except
    the stiffnesses.
    """

    _TABLE: ClassVar[str] = "Sec. 2.6.1"

    k_0x: float = param("N", doc="uncoupled longitudinal slip stiffness, per unit slip ratio")
    k_0y: float = param("N", doc="uncoupled cornering stiffness, per unit side-slip ratio")
    a_1: float = param("1", -_INF, _INF, doc="coupling coefficient of (2.61)")
    a_2: float = param("1", -_INF, _INF, doc="coupling coefficient of (2.62), numerator")
    a_3: float = param("1", -_INF, _INF, doc="coupling coefficient of (2.62), denominator")
    lambda_sm0: float = param("1", doc="uncoupled peak longitudinal slip ratio")
    lambda_max: float = param("1", doc="x_max of (2.28) for F_x")
    alpha_x: float = param("1", 0.0, 1.0, open=False, doc="force fraction alpha of (2.28) left at lambda_max")
    lambda_gm0: float = param("1", doc="uncoupled peak side-slip ratio tan(gamma)")
    x_max: float = param("1", doc="x_max of (2.28) for F_y, side-slip ratio")
    alpha_y: float = param(
        "1", 0.0, 1.0, open=False, doc="force fraction alpha of (2.28) left at x_max (printed as a second alpha_x)"
    )

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (
        Relation("lambda_sm0 < lambda_max", ("lambda_sm0", "lambda_max"), lambda p: p.lambda_sm0 < p.lambda_max),
        Relation("lambda_gm0 < x_max", ("lambda_gm0", "x_max"), lambda p: p.lambda_gm0 < p.x_max),
    )


# -- Table 3.1 ------------------------------------------------------------------
@dataclass(frozen=True)
class BikebotParams(ParamSet):
    """Bikebot parameters of Ch.3 (Table 3.1), SI units, angles in rad."""

    _TABLE: ClassVar[str] = "Table 3.1"

    m: float = param("kg", doc="total mass, gyro actuator included")
    I_x: float = param("kg m^2", doc="roll inertia about the x-axis through B")
    I_wx: float = param("kg m^2", doc="gyro-flywheel inertia about x (I_wxz = I_wz - I_wx)")
    I_wz: float = param("kg m^2", doc="gyro-flywheel inertia about its spin axis z")
    h_b: float = param("m", doc="height of the mass centre B")
    l_b: float = param("m", doc="horizontal distance C2 to B")
    l: float = param("m", doc="wheelbase")
    l_t: float = param("m", 0.0, _INF, open=(False, True), doc="trail")
    xi: float = param("rad", 0.0, _HALF_PI, display="deg", doc="caster angle")
    R_t: float = param("m", doc="wheel radius")
    g: float = param("m/s^2", doc="gravitational acceleration")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (_l_b_below_l(),)


# -- Table 4.1 ------------------------------------------------------------------
@dataclass(frozen=True)
class PSECRParams(ParamSet):
    """PSECR sensor and tire parameters of Ch.4 (Table 4.1), SI units."""

    _TABLE: ClassVar[str] = "Table 4.1"

    E: float = param("Pa", doc="Young's modulus of the rubber")
    R_o: float = param("m", doc="outer radius of the rubber layer")
    h: float = param("m", doc="half the rubber-layer thickness")
    A_s: float = param("m^2", doc="sensor-cell area")
    K_1: float = param("V/N", doc="gain of sensor cell 1 in (4.20)")
    K_2: float = param("V/N", doc="gain of sensor cell 2 in (4.20)")
    K_3: float = param("V/N", doc="gain of sensor cell 3 in (4.20)")
    K_4: float = param("V/N", doc="gain of sensor cell 4 in (4.20)")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (_layer_inside_radius(),)


# -- Table 4.2 ------------------------------------------------------------------
@dataclass(frozen=True)
class BeamSpringParams(ParamSet):
    """Beam-spring network tire parameters of Ch.4 (Table 4.2), SI units."""

    _TABLE: ClassVar[str] = "Table 4.2"

    E: float = param("Pa", doc="Young's modulus of the rubber")
    G: float = param("Pa", doc="shear modulus of the rubber")
    nu: float = param("1", -1.0, 0.5, doc="Poisson's ratio")
    mu: float = param("1", doc="tire-road friction coefficient")
    theta_0: float = param(
        "rad", 0.0, math.pi, open=(True, False), display="deg",
        doc="cross-section angle of the normal-pressure model (4.2)",
    )
    R_o: float = param("m", doc="outer radius of the rubber layer")
    c: float = param("m", doc="beam side length")
    h: float = param("m", doc="half the rubber-layer thickness")
    N: int = param("1", 1.0, _INF, open=(False, True), integer=True, doc="number of beams")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (_layer_inside_radius(),)


# -- Table 5.1 ------------------------------------------------------------------
@dataclass(frozen=True)
class RiderSensingParams(ParamSet):
    """Inertial/force sensor-fusion parameters of Ch.5 (Table 5.1), SI units."""

    _TABLE: ClassVar[str] = "Table 5.1"

    alpha: float = param("rad", -_HALF_PI, _HALF_PI, display="deg", doc="bicycle-IMU tilt about y")
    gamma: float = param("rad", -_HALF_PI, _HALF_PI, display="deg", doc="seat-rod tilt")
    g: float = param("m/s^2", doc="gravitational acceleration")
    l_s: float = param("m", doc="seat position from C2, horizontal")
    h_s: float = param("m", doc="seat position from C2, vertical")
    l_b: float = param("m", doc="bicycle mass centre B from C2, horizontal")
    h_b: float = param("m", doc="bicycle mass centre B from C2, vertical")
    p_x: float = param("m", doc="bicycle IMU position from C2, horizontal")
    p_z: float = param("m", doc="bicycle IMU position from C2, vertical")
    L_1: float = param("m", doc="seat origin S to the JR3 sensor")
    L_x: float = param("m", doc="front-rear load-cell spacing")
    L_y: float = param("m", doc="lateral load-cell spacing")
    L_m: float = param("m", doc="seat origin S to the rear load cells")
    Delta_T: float = param("s", doc="EKF sampling period (text below (5.16))")


# -- Table 6.1 ------------------------------------------------------------------
@dataclass(frozen=True)
class RiderBicycleParams(ParamSet):
    """Rider-bicycle parameters of Ch.6 (Table 6.1), SI units, angles in rad."""

    _TABLE: ClassVar[str] = "Table 6.1"

    m: float = param("kg", doc="bicycle mass")
    m_h: float = param("kg", doc="rider-trunk point mass")
    h_b: float = param("m", doc="height of the bicycle mass centre B")
    h_h: float = param("m", doc="distance from the trunk mass centre H to the seat")
    l: float = param("m", doc="wheelbase")
    l_t: float = param("m", 0.0, _INF, open=(False, True), doc="trail")
    l_b: float = param("m", doc="horizontal distance C2 to B")
    c: float = param("m", doc="horizontal distance C2 to H")
    xi: float = param("rad", 0.0, _HALF_PI, display="deg", doc="caster angle")
    g: float = param("m/s^2", doc="gravitational acceleration")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (_l_b_below_l(),)
