"""Ch.5 parameters: Table 5.1 with the trunk of Table 6.1 and the assumed values (`Ch5Assumptions`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from singletrack._validate import finite, positive
from singletrack.models.params import RiderBicycleParams, RiderSensingParams, load_params


@dataclass(frozen=True)
class Ch5Assumptions:
    """Ch.5 quantities the dissertation does not give, with the reason for each value.

    Attributes
    ----------
    h : float
        Rider IMU (level T6) to seat distance of (5.8), m. 0.40 m: the seat-to-T6 distance
        of a 1.76 m rider (seated hip-to-shoulder height ~0.55 m, T6 about 3/4 up).
    d_x, d_z : float
        Horizontal / vertical distance from the handlebar to the seat in (5.12), m. 0.55 m
        and 0.10 m: a mountain bike with a 0.26 m seat set-back (l_s) and a ~0.8 m
        seat-to-bar reach measured from C2.
    x_V, y_V : float
        Upright-trunk CoP in the seat frame, m ("obtained for each subject"): 0.05 m behind
        the load-cell midpoint offset, 0 laterally (a symmetric rider).
    tau_b : float
        Time constant of the gyro bias model (5.15), s; the text does not list it. 50 s: the
        order of the bias correlation time of consumer MEMS gyros (Allan-variance minimum
        at 10-100 s).
    sigma_b : float
        Stationary standard deviation of the bias (5.15), rad/s. 0.2 deg/s: in-run bias
        drift of consumer MEMS gyros after turn-on offset removal.
    """

    h: float = 0.40
    d_x: float = 0.55
    d_z: float = 0.10
    x_V: float = 0.05
    y_V: float = 0.0
    tau_b: float = 50.0
    sigma_b: float = math.radians(0.2)

    def __post_init__(self) -> None:
        for f in fields(self):
            finite(f"Ch5Assumptions.{f.name}", getattr(self, f.name))
        for name in ("h", "d_x", "tau_b", "sigma_b"):
            positive(f"Ch5Assumptions.{name}", getattr(self, name))


#: Order of the CasADi parameter vector ``p`` of every symbolic function here.
PARAM_NAMES: tuple[str, ...] = (
    "alpha", "gamma", "g", "l_s", "h_s", "l_b", "h_b", "p_x", "p_z", "L_1", "L_x", "L_y", "L_m",
    "m_h", "h_h", "h", "d_x", "d_z", "x_V", "y_V", "tau_b", "sigma_b",
)


@dataclass(frozen=True)
class Ch5Params:
    """Everything Ch.5 needs: Table 5.1, the trunk of Table 6.1, and the assumptions.

    Attributes
    ----------
    sensing : RiderSensingParams
        Table 5.1 (SI).
    m_h, h_h : float
        Trunk point mass (kg) and its distance to the seat (m), Table 6.1.
    assumptions : Ch5Assumptions
    """

    sensing: RiderSensingParams
    m_h: float
    h_h: float
    assumptions: Ch5Assumptions = field(default_factory=Ch5Assumptions)

    def __post_init__(self) -> None:
        for name in ("m_h", "h_h"):
            positive(f"Ch5Params.{name}", getattr(self, name))

    def vector(self) -> np.ndarray:
        """Parameter vector in :data:`PARAM_NAMES` order, SI units, shape (22,)."""
        s, a = self.sensing, self.assumptions
        vals = {**s.as_dict(), "m_h": self.m_h, "h_h": self.h_h, **{f.name: getattr(a, f.name) for f in fields(a)}}
        return np.array([float(vals[k]) for k in PARAM_NAMES])

    def __getattr__(self, name: str):
        # Flat read access (p.alpha, p.h, ...) over the three sources.
        if name in ("sensing", "assumptions"):
            raise AttributeError(name)
        for src in (self.sensing, self.assumptions):
            if hasattr(src, name):
                return getattr(src, name)
        raise AttributeError(f"Ch5Params has no parameter {name!r}")


def ch5_params(sensing: RiderSensingParams | None = None, rider: RiderBicycleParams | None = None,
               assumptions: Ch5Assumptions | None = None) -> Ch5Params:
    """Default Ch.5 parameters: Table 5.1 + ``m_h, h_h`` of Table 6.1 + :class:`Ch5Assumptions`."""
    sensing = sensing or load_params("rider_sensing")
    rider = rider or load_params("rider_bicycle")
    return Ch5Params(sensing, rider.m_h, rider.h_h, assumptions or Ch5Assumptions())


def _p(p):
    """Unpack a parameter vector (SX or array) into a dict by name."""
    return {k: p[i] for i, k in enumerate(PARAM_NAMES)}
