"""Rider-bicycle pose sensing (Ch.5): IMU kinematics, trunk dynamics, seat force/torque sensors.

Frames and conventions (SAE, z down, as Sec. 5.3)
-------------------------------------------------
``N`` is the ground frame, ``R`` the yaw frame (``R = N rotated by R_z(psi)``, origin at
the rear contact C2), ``B`` the bicycle frame ``R_x(phi_b)`` from ``R``, ``I_b`` the bicycle
IMU frame ``R_x(phi_b) R_y(alpha)`` and ``I_h`` the rider IMU frame ``R_x(phi_h) R_y(theta)
R_x(phi)`` (X-Y-X Euler angles from ``R``). The trunk axis is the ``x``-axis of ``I_h``:
``rho_H = h_h R_x(phi_h) R_y(theta) e_x`` (App. F), so an upright trunk has ``theta = 90
deg``. Gravity is ``g_N = [0, 0, g]``. Accelerometers read the *specific force*
``R^T (a - g_N)`` (a sensor at rest reads ``-g`` along its down axis); see the errata for
the sign the text uses in (5.5)-(5.6).

Contents
--------
* gyroscope kinematics (5.1)-(5.2) and their inverses (5.3)-(5.4) (derived, and the printed
  (5.4) for comparison);
* accelerometer models (5.5)-(5.6) derived from the exact point kinematics (including the
  lateral acceleration ``v_b psidot`` of C2 that (5.5) drops), and their inverses, the
  analogues of (5.7)-(5.8), with the text's approximation ``phi_b'' = 0``;
* the trunk dynamics (5.9) derived from the Lagrangian of App. F with
  :func:`singletrack.models.lagrange.bloch_equations`, and (F.1) as printed;
* the seat force/torque transformation (5.10), the centre of pressure, the torque estimates
  (5.11)-(5.12) and the roll estimate (5.13), with exact inverses used to synthesize sensor data;
* :func:`ekf_model`: the EKF state equation (5.16) and outputs (5.18) with the level-shoulder
  virtual measurement (5.17), as a :class:`singletrack.models.core.Model`.

Parameters
----------
Table 5.1 (``load_params("rider_sensing")``) lacks the trunk mass and length; they are
taken from Table 6.1 (``m_h = 65 kg``, ``h_h = 0.47 m``), the same rider-bicycle model of
the same dissertation. (For the Ch.5 subjects, 70 +- 7 kg, Winter's head-arms-trunk
fraction 0.678 would give 47 kg; the torques scale with ``m_h`` and the EKF uses the same
value as the synthetic truth, so the choice changes magnitudes, not the estimator.) The
remaining values the text does not give are in :class:`Ch5Assumptions`, each with its reason.
"""

from singletrack.models.rider_ch5.ekf_model import EKF_INPUTS, EKF_OUTPUTS, EKF_STATES, ekf_model
from singletrack.models.rider_ch5.kinematics import (
    KinematicSymbols,
    Rx,
    Ry,
    Rz,
    accel_bicycle,
    accel_rider,
    bicycle_accel_inverse,
    bicycle_imu_position,
    gyro_bicycle,
    gyro_rider,
    kinematic_symbols,
    printed_accel_bicycle,
    printed_qh_dot,
    qb_dot,
    qh_dot,
    rider_accel_inverse,
    seat_position,
    trunk_axis,
)
from singletrack.models.rider_ch5.kinematics import _g_R as _g_R  # private, read by tests/test_rider_ch5.py
from singletrack.models.rider_ch5.kinematics import (
    _point_acceleration_R as _point_acceleration_R,  # private, read by tests/test_rider_ch5.py
)
from singletrack.models.rider_ch5.kinematics import (
    _rider_gyro_parts as _rider_gyro_parts,  # private, read by tests/test_rider_ch5.py
)
from singletrack.models.rider_ch5.params import PARAM_NAMES, Ch5Assumptions, Ch5Params, ch5_params
from singletrack.models.rider_ch5.params import _p as _p  # private, read by the tests
from singletrack.models.rider_ch5.seat_sensors import (
    center_of_pressure,
    load_cells_from_cop,
    roll_from_seat_force,
    seat_moments_from_torques,
    seat_wrench_from_sensor,
    sensor_from_seat_wrench,
    torque_estimates,
)
from singletrack.models.rider_ch5.trunk import (
    level_shoulder,
    printed_output_jacobian,
    printed_trunk_dynamics,
    trunk_coefficients,
    trunk_dynamics,
)

__all__ = [
    "Ch5Assumptions",
    "Ch5Params",
    "ch5_params",
    "PARAM_NAMES",
    "Rx",
    "Ry",
    "Rz",
    "gyro_bicycle",
    "gyro_rider",
    "qb_dot",
    "qh_dot",
    "printed_qh_dot",
    "KinematicSymbols",
    "kinematic_symbols",
    "bicycle_imu_position",
    "seat_position",
    "trunk_axis",
    "accel_bicycle",
    "accel_rider",
    "printed_accel_bicycle",
    "bicycle_accel_inverse",
    "rider_accel_inverse",
    "trunk_dynamics",
    "printed_trunk_dynamics",
    "trunk_coefficients",
    "printed_output_jacobian",
    "level_shoulder",
    "seat_wrench_from_sensor",
    "sensor_from_seat_wrench",
    "center_of_pressure",
    "load_cells_from_cop",
    "torque_estimates",
    "roll_from_seat_force",
    "seat_moments_from_torques",
    "ekf_model",
    "EKF_STATES",
    "EKF_INPUTS",
    "EKF_OUTPUTS",
]
