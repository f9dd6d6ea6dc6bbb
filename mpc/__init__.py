"""Everything that runs inside a control loop: the simulator, the Controller protocol, controllers.

simulate, MeasurementNoise, Disturbance
    The closed-loop simulator (`singletrack.mpc.simulation`).
Controller, Measurement, FeedForward, ConstantControl
    The controller protocol and open-loop controllers (`singletrack.mpc.controller`).
EICTracking
    The dissertation's EIC trajectory tracking, §2.5 (`singletrack.mpc.eic`).
VelocityFieldPathFollowing
    The dissertation's velocity-field path following, §2.6 (`singletrack.mpc.velocity_field`).
SteerStepController
    The demo's steer step into a steady turn (`singletrack.mpc.steer_step`).
NMPCTracking
    Nonlinear MPC trajectory tracking, full NLP or real-time iteration (`singletrack.mpc.nmpc.tracking`).
NMPCPathFollowing, PathFollowingOptions
    Nonlinear MPC path following: contouring and lag errors, progress reward, the path parameter
    as a state (`singletrack.mpc.nmpc.path`).
FilteredController, ModelStateFilter
    A state filter (EKF over the prediction model) in front of any controller (`singletrack.mpc.filtered`).
DiscreteEKF, run_rider_filter, strapdown
    The extended Kalman filter over a `Model` and the Ch.5 rider filter (`singletrack.mpc.estimation`).
"""

from singletrack.mpc.controller import ConstantControl, Controller, FeedForward, Measurement
from singletrack.mpc.eic import EICGains, EICLimits, EICTracking
from singletrack.mpc.estimation import (
    DiscreteEKF,
    EKFOptions,
    FilterResult,
    RiderFilterOptions,
    nees,
    run_rider_filter,
    strapdown,
)
from singletrack.mpc.filtered import FilteredController, ModelStateFilter, StateFilterOptions
from singletrack.mpc.nmpc import NMPCOptions, NMPCPathFollowing, NMPCTracking, PathFollowingOptions
from singletrack.mpc.simulation import Disturbance, MeasurementNoise, SimulationWarning, Termination, simulate
from singletrack.mpc.steer_step import SteerStepController, SteerStepOptions
from singletrack.mpc.velocity_field import VelocityFieldOptions, VelocityFieldPathFollowing

__all__ = [
    "simulate", "MeasurementNoise", "Disturbance", "SimulationWarning", "Termination",
    "Controller", "Measurement", "FeedForward", "ConstantControl",
    "EICTracking", "EICGains", "EICLimits",
    "VelocityFieldPathFollowing", "VelocityFieldOptions",
    "SteerStepController", "SteerStepOptions",
    "NMPCTracking", "NMPCOptions", "NMPCPathFollowing", "PathFollowingOptions",
    "FilteredController", "ModelStateFilter", "StateFilterOptions",
    "DiscreteEKF", "EKFOptions", "FilterResult", "RiderFilterOptions", "run_rider_filter", "strapdown", "nees",
]
