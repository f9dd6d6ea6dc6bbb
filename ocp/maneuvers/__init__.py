"""Minimum-time maneuvers of the Ch.2 motorcycle, runnable by name.

==========================  ================================================================
``agile-eight-laptime``     minimum time of one flying lap of the agile "8" (2.67) within a
                            corridor of +-w (default 1.5 m) about the curve
``eight-laptime``           the same on the "8" of (2.66)
``lane-change``             an ISO 3888-1-like double lane change at maximum entry speed
                            (`LaneChange`; coasting: no longitudinal slip)
==========================  ================================================================

`run_maneuver` (`singletrack.ocp.maneuvers.run`) solves one by name with mesh
refinement and returns an `OCPResult` in time.  The parts:

`singletrack.ocp.maneuvers.options`
    `ManeuverOptions`, `MANEUVERS`.
`singletrack.ocp.maneuvers.models`
    The augmented motorcycle (`augmented_model`, `maneuver_model`) and the
    reference curves (`maneuver_curve`).
`singletrack.ocp.maneuvers.guesses`
    Initial guesses: kinematic, TOPP, spatial (`kinematic_guess`,
    `topp_guess`, `spatial_guess`).
`singletrack.ocp.maneuvers.laps`
    The lap OCPs, in the spatial formulation (default) or in time, and the
    mapping of a spatial lap back to time (`build_maneuver`,
    `time_domain_lap`, `verification_errors`); its docstring states the
    formulation and why the load-transfer loop margin is bounded.
`singletrack.ocp.maneuvers.run`
    `run_maneuver`: the mesh-refinement loop.
`singletrack.ocp.maneuvers.lane_change`
    The double lane change (`LaneChange`, `build_lane_change`).
"""

from singletrack.ocp.contact_limits import load_loop_margin_function
from singletrack.ocp.maneuvers.guesses import kinematic_guess, spatial_guess, topp_guess
from singletrack.ocp.maneuvers.lane_change import (
    LaneChange,
    build_lane_change,
    lane_change_guess,
    point_mass_speed_bound,
)
from singletrack.ocp.maneuvers.laps import (
    SPATIAL_HEADING_ERROR_MAX,
    build_maneuver,
    time_domain_lap,
    verification_errors,
)
from singletrack.ocp.maneuvers.models import augmented_model, maneuver_curve, maneuver_model
from singletrack.ocp.maneuvers.options import MANEUVERS, ManeuverOptions
from singletrack.ocp.maneuvers.run import run_maneuver

__all__ = [
    # the former singletrack.ocp.maneuvers module
    "ManeuverOptions", "MANEUVERS", "augmented_model", "build_maneuver", "kinematic_guess", "LaneChange",
    "load_loop_margin_function", "maneuver_curve", "maneuver_model", "run_maneuver", "spatial_guess",
    "time_domain_lap", "topp_guess", "verification_errors", "SPATIAL_HEADING_ERROR_MAX",
    # the former singletrack.ocp.lane_change module
    "build_lane_change", "lane_change_guess", "point_mass_speed_bound",
]
