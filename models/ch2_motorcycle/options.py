"""Names, units, mirror signs and options of the Ch.2 motorcycle; its `MotorcycleInfo` and actuator limits."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from singletrack._validate import one_of, positive
from singletrack.errors import ConfigError
from singletrack.models.core import Model, ModelInfo
from singletrack.models.limits import ActuatorLimits

STATE_NAMES = ("X", "Y", "psi", "phi_b", "dphi_b", "v_rx", "v_ry", "sigma")
STATE_UNITS = ("m", "m", "rad", "rad", "rad/s", "m/s", "m/s", "1")
STATE_DESCRIPTIONS = (
    "rear contact C2, X in N",
    "rear contact C2, Y in N",
    "yaw angle",
    "roll angle of the rear frame",
    "roll rate",
    "longitudinal velocity of C2 in the wheelbase frame",
    "lateral velocity of C2 in the wheelbase frame",
    "kinematic steering variable tan(phi_g) = l/R (2.1)",
)
CONTROL_NAMES = ("omega_sigma", "lambda_fs", "lambda_rs")
CONTROL_UNITS = ("1/s", "1", "1")
CONTROL_DESCRIPTIONS = (
    "virtual steering velocity d(sigma)/dt (2.16)",
    "front longitudinal slip ratio (2.22), > 0 braking",
    "rear longitudinal slip ratio (2.22), > 0 braking, < 0 traction",
)
# Mirror about the X-Z plane: lateral quantities flip sign.
STATE_MIRROR = (1.0, -1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0)
CONTROL_MIRROR = (-1.0, 1.0, 1.0)

# Physical parameters that enter the symbolic model (the p vector), in order.
BODY_PARAMS = ("m", "l_b", "l", "l_t", "h_b", "xi", "R_t", "g", "I_xx", "I_yy", "I_zz", "I_xz", "J_s", "C_d")
PIECEWISE_TIRE_PARAMS = (
    "k_lambda", "lambda_sm", "lambda_max", "alpha_x",
    "k_gamma", "lambda_gm", "gamma_ratio_max", "alpha_y", "k_phi", "F_z_nominal",
)
COUPLED_TIRE_PARAMS = ("k_0x", "k_0y", "a_1", "a_2", "a_3", "lambda_sm0", "lambda_max", "alpha_x",
                        "lambda_gm0", "x_max", "alpha_y")

TireKind = Literal["piecewise", "smooth", "coupled", "coupled_smooth", "none"]
TIRE_KINDS = ("piecewise", "smooth", "coupled", "coupled_smooth", "none")


@dataclass(frozen=True)
class MotorcycleOptions:
    """Options of the Ch.2 motorcycle model.

    Attributes
    ----------
    tire : {"piecewise", "smooth", "coupled", "coupled_smooth", "none"}
        Exact piecewise-linear law (2.28)-(2.30) (the plant), its smooth
        variant (for gradient-based solvers), the coupled law (2.61)-(2.62),
        its smooth variant, or no tire forces at all ("none": the bare
        constrained mechanics, used for the energy check).
    sharpness : float
        Softplus sharpness of the smooth laws, 1/(slip ratio).  The smooth law
        is within ``tires.smooth_error_bound`` of the exact one: 31.6 N at the
        default for Table 2.1's longitudinal law at nominal load (0.8% of its
        4150 N peak); keep ``sharpness * x_m >~ 100``.
    v_eps : float
        Low-speed regularization of slip denominators, m/s (> 0).
    load_transfer : bool
        Normal loads from (2.31) (True) or static loads (False).
    """

    tire: TireKind = "piecewise"
    sharpness: float = 1000.0
    v_eps: float = 0.5
    load_transfer: bool = True

    def __post_init__(self) -> None:
        one_of("MotorcycleOptions.tire", self.tire, TIRE_KINDS)
        positive("MotorcycleOptions.sharpness", self.sharpness)
        positive("MotorcycleOptions.v_eps", self.v_eps, unit="m/s")

    @property
    def coupled(self) -> bool:
        return self.tire.startswith("coupled")

    @property
    def smooth(self) -> bool:
        return self.tire in ("smooth", "coupled_smooth")


@dataclass(frozen=True)
class MotorcycleInfo(ModelInfo):
    """`ModelInfo` of the Ch.2 motorcycle; ``model.info.find(MotorcycleInfo)`` tells a motorcycle apart.

    Attributes
    ----------
    params : MotorcycleParams
        Table 2.1 values the model was built with.
    tire_params : CoupledTireParams
        §2.6.1 constants of the coupled tire laws.
    options : MotorcycleOptions
        Tire law and regularizations.
    implicit : casadi.Function
        ``(x, u, acc, p) -> (residual, forces, loads, M, b, J_F)``: the implicit
        form of the equations of motion with the load transfer (2.31), see `motorcycle`.
    """

    tire_params: object = None
    options: MotorcycleOptions = MotorcycleOptions()
    implicit: object = None


def motorcycle_info(model: Model, who: str) -> MotorcycleInfo:
    """The `MotorcycleInfo` of ``model`` (or of the motorcycle it was derived from).

    Raises
    ------
    ConfigError
        When ``model`` is not built by `motorcycle` (nor derived from one); ``who`` names the caller.
    """
    info = model.info.find(MotorcycleInfo) if isinstance(model, Model) else None
    if info is None:
        raise ConfigError(f"{who}: model {getattr(model, 'name', model)!r} is not a motorcycle() model; "
                          "accepted: singletrack.models.motorcycle(...) or a model derived from it")
    return info


def motorcycle_actuator_limits(omega_sigma_max: float = 1.0, lambda_front_max: float = 0.1,
                               lambda_rear_max: float = 0.1) -> ActuatorLimits:
    """Actuator limits of the Ch.2 motorcycle's controls, shared by the plant, EIC, NMPC and compare.

    Parameters
    ----------
    omega_sigma_max : float
        ``|omega_sigma| = |d sigma / dt|`` limit, 1/s.
    lambda_front_max : float
        Front slip-ratio limit, 1: front brakes only, ``0 <= lambda_fs <= lambda_front_max``
        (Remark 2.3).
    lambda_rear_max : float
        Rear slip-ratio limit, 1: ``|lambda_rs| <= lambda_rear_max`` (drive and brake).
        The defaults 0.1 sit at the peaks ``lambda_sm`` of Table 2.1: beyond them the
        tire law falls and the slip is unstable.

    Returns
    -------
    ActuatorLimits
        Keyed by ``omega_sigma``, ``lambda_fs``, ``lambda_rs``.
    """
    w = positive("omega_sigma_max", omega_sigma_max, unit="1/s")
    lf = positive("lambda_front_max", lambda_front_max)
    lr = positive("lambda_rear_max", lambda_rear_max)
    return ActuatorLimits({"omega_sigma": (-w, w), "lambda_fs": (0.0, lf), "lambda_rs": (-lr, lr)})
