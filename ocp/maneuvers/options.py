"""Options of the maneuver OCPs: `ManeuverOptions`, and the maneuver names `MANEUVERS`."""

from __future__ import annotations

from dataclasses import dataclass

from singletrack._validate import in_range, integer, nonnegative, one_of, positive
from singletrack.errors import ConfigError
from singletrack.models.tires.sets import TIRE_SETS
from singletrack.ocp.transcription import TranscriptionOptions

__all__ = ["ManeuverOptions", "MANEUVERS"]

#: the maneuvers `singletrack.ocp.maneuvers.run_maneuver` runs by name (package docstring)
MANEUVERS = ("agile-eight-laptime", "eight-laptime", "lane-change")


@dataclass(frozen=True)
class ManeuverOptions:
    """Options of a maneuver OCP.

    Attributes
    ----------
    N : int
        Mesh intervals.
    transcription : {"radau", "hermite-simpson", "multiple-shooting"}
    degree : int
        Radau degree.
    residual : {"difference", "rate"}
        The collocation rows' form (`singletrack.ocp.transcription.TranscriptionOptions.residual`):
        ``"rate"`` divides them by the interval length, which keeps MUMPS' factorization
        linear in N on fine meshes (docs/reproduction.md, "OCP at scale, sixth session").
    solver : {"ipopt", "fatrop", "sqpmethod"}
    corridor : float
        Half width w of the corridor about the curve, m (> 0).
    phi_max_deg, steer_max_deg : float
        Limits on |phi_b| and |phi_s|, deg.
    steer_rate_max : float
        Limit on |omega_sigma| = |d tan(phi_g)/dt|, 1/s.
    v_min : float
        Minimum forward speed, m/s.
    v_guess : float or None
        Speed of the kinematic initial guess, m/s (None: from the curvature, see `guesses.guess_speed`).
    max_iter : int
        Solver iteration limit (per phase).
    slip_margin : float
        Slips are kept within ``slip_margin`` times the peaks ``lambda_sm``,
        ``tan(lambda_gm)``: the smooth law's kink sits at the peak, and a
        constraint active on a kink stalls Newton's method (0 < margin <= 1).
    tire : {"coupled_smooth", "smooth"}
        Tire law of the OCP model (`MotorcycleOptions.tire`): the smooth
        coupled law (2.61)-(2.62) of Sec. 2.6.1 (the issue's choice, and
        the law of the closed-loop comparisons' plant), or the smooth form
        of Table 2.1's uncoupled piecewise law (2.28)-(2.30).
    tire_set : {"table-2-1", "road"}
        Gains of the tire law (`singletrack.models.tires.sets`): Table 2.1's and
        Sec. 2.6.1's as printed, or scaled to a road tyre's peak friction 1.2
        (TRL PPR496; same peak slips, lower stiffnesses).
    contact_limits : bool
        Impose the contact-force limits of `singletrack.ocp.contact_limits`
        (True): per wheel the friction ellipse of the slip-law force plus the
        reaction of the kinematic yaw (2.5), at the dynamic normal load,
        which must be >= 0.  The tire laws alone do not bound the yaw
        reaction (errata E47).
    sharpness : float
        Softplus sharpness of the smooth tire law (`MotorcycleOptions.sharpness`), 1.
    load_loop_margin : float
        Lower bound on ``D = det(M + J_F G) / det(M)`` (see
        `load_loop_margin_function`), 1.  The load-transfer loop (2.31) of
        the no-pitch model is singular at ``D = 0`` (loads go to +-inf) and
        nonphysical beyond; without this bound the minimum-time optimum
        rides front braking against rear traction across ``D = 0`` and the
        re-simulation of its controls fails (0 < margin < 1).
    slip_regularization : float
        Weight ``r`` of ``r int ((lambda_fs / lambda_sm)^2 + (lambda_rs / lambda_sm)^2) dt``
        added to the lap time (dimensionless, >= 0): it removes the
        interval-to-interval chattering of the slip controls on singular
        arcs, at a lap-time cost bounded by ``r T``.
    guess : {"kinematic", "topp"}
        Default initial guess of the lap maneuvers: constant speed
        (`kinematic_guess`, speed ``v_guess``) or the point-mass TOPP speed
        profile at ``slip_margin`` of the tire peaks and ``phi_max_deg``
        (`topp_guess`).
    refine : bool
        Mesh refinement: after a successful solve, `OCPResult.verify`
        re-simulates the controls (once per mesh); the intervals whose local
        position deviation exceeds ``position_tol`` or whose roll deviation
        exceeds ``roll_tol_deg`` are split (`singletrack.ocp.mesh.refine_fractions`,
        up to ``max_N`` intervals in all), the others kept, and the OCP is
        re-solved from the coarser solution.
    max_N : int
        Largest mesh of the refinement.
    position_tol : float
        Verification tolerance on ``X, Y``, m (the issue: 1 cm).
    roll_tol_deg : float
        Verification tolerance on ``phi_b``, deg (the issue: 0.5 deg).
    formulation : {"spatial", "time"}
        Independent variable of the lap maneuvers: the curve parameter
        ``tau`` (`singletrack.ocp.spatial`: curvilinear coordinates, the
        mesh fixed in space, the lap time a state) or time (free final
        time, ``tau`` a state with the foot-point equality).  The lane
        change is always in time.  Results are returned in time either way.
    homotopy : bool
        Solve a fixed-time corridor-tracking OCP first (from the kinematic
        guess) and start the minimum-time OCP from its solution.  Off by
        default: at N = 40 the tracking phase stopped with
        Error_In_Step_Computation while the direct minimum-time solve converged.
    path_file : str or None
        CSV of x, y waypoints (m) of a closed path (`singletrack.ocp.paths.WaypointCurve`: a
        C^4 periodic quintic spline), the curve of the maneuver ``"path-file-laptime"``
        (`singletrack.ocp.maneuvers.laps.PATH_FILE_LAP`); None for the catalogue's curves.
    parameters : tuple of (str, float) pairs
        Overrides of the motorcycle's parameters, applied after ``tire_set``
        (`singletrack.ocp.maneuvers.models.maneuver_params`): a Table 2.1 or
        Sec. 2.6.1 parameter by name, in SI units (e.g. ``(("h_b", 0.7),)``),
        or ``"friction_scale"``, a factor on the tire laws' force gains (the
        peak force-to-load ratios scale by it, the peak slips are kept).  An
        unknown name or a non-physical value is a `ConfigError` when the
        model is built, before any solve.
    """

    N: int = 40
    transcription: str = "radau"
    degree: int = 3
    residual: str = "difference"
    solver: str = "ipopt"
    corridor: float = 1.5
    phi_max_deg: float = 55.0
    steer_max_deg: float = 35.0
    steer_rate_max: float = 2.0
    v_min: float = 1.0
    v_guess: float | None = None
    max_iter: int = 2000
    homotopy: bool = False
    formulation: str = "spatial"
    refine: bool = True
    guess: str = "kinematic"
    max_N: int = 320
    position_tol: float = 0.01
    roll_tol_deg: float = 0.5
    tire: str = "coupled_smooth"
    tire_set: str = "table-2-1"
    contact_limits: bool = True
    sharpness: float = 1000.0
    slip_margin: float = 0.9
    load_loop_margin: float = 0.25
    slip_regularization: float = 0.0
    path_file: str | None = None
    parameters: tuple = ()

    def __post_init__(self) -> None:
        integer("ManeuverOptions.N", self.N, minimum=4)
        for name in ("corridor", "phi_max_deg", "steer_max_deg", "steer_rate_max", "v_min"):
            positive(f"ManeuverOptions.{name}", getattr(self, name))
        for name in ("phi_max_deg", "steer_max_deg"):
            in_range(f"ManeuverOptions.{name}", getattr(self, name), 0.0, 90.0, unit="deg", closed=(False, False))
        one_of("ManeuverOptions.formulation", self.formulation, ("spatial", "time"))
        if self.homotopy and self.formulation == "spatial":
            raise ConfigError("ManeuverOptions: homotopy is a phase of the time formulation; pass formulation='time'")
        one_of("ManeuverOptions.tire", self.tire, ("coupled_smooth", "smooth"))
        one_of("ManeuverOptions.tire_set", self.tire_set, TIRE_SETS)
        one_of("ManeuverOptions.guess", self.guess, ("kinematic", "topp"))
        integer("ManeuverOptions.max_N", self.max_N, minimum=4)
        for name in ("position_tol", "roll_tol_deg"):
            positive(f"ManeuverOptions.{name}", getattr(self, name))
        nonnegative("ManeuverOptions.slip_regularization", self.slip_regularization)
        in_range("ManeuverOptions.load_loop_margin", self.load_loop_margin, 0.0, 1.0, closed=(False, False))
        TranscriptionOptions(method=self.transcription, degree=self.degree, residual=self.residual)
