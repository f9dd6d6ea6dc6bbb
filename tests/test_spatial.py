"""Spatial (curvilinear) formulation: frame, coordinate maps and the transformed dynamics."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from singletrack.errors import ModelError
from singletrack.models.ch2_motorcycle import motorcycle
from singletrack.models.core import Model
from singletrack.ocp import paths
from singletrack.ocp.spatial import CurveFrame, from_cartesian, spatial_model, to_cartesian


@pytest.fixture(scope="module")
def agile():
    tr = paths.agile_eight_2_67()
    base = motorcycle(tire="coupled_smooth")
    return tr, base, spatial_model(base, CurveFrame.lissajous(tr))


def test_frame_of_a_circle_is_exact():
    # P(tau) = R (cos tau, sin tau): sigma = R, kappa = 1/R, tangent (-sin, cos)
    tau = ca.SX.sym("tau")
    R = 4.0
    fr = CurveFrame.from_expression(tau, R * ca.cos(tau), R * ca.sin(tau))
    v = fr.evaluate(np.linspace(0.0, 6.0, 7))
    # closed forms evaluated by AD: agreement to rounding
    np.testing.assert_allclose(v["sigma"], R, rtol=1e-14)
    np.testing.assert_allclose(v["kappa"], 1.0 / R, rtol=1e-13)
    np.testing.assert_allclose(v["t_x"], -np.sin(np.linspace(0.0, 6.0, 7)), atol=1e-15)
    # unwrapped heading: tau + pi/2, continuous past pi
    np.testing.assert_allclose(v["psi_p"], np.linspace(0.0, 6.0, 7) + math.pi / 2, atol=1e-13)


def test_lissajous_frame_matches_the_arc_length_path():
    tr = paths.agile_eight_2_67()
    fr = CurveFrame.lissajous(tr)
    path = tr.path()
    s = np.linspace(0.0, path.length, 50)
    tau = np.asarray(path.tau_of_s(s))
    v = fr.evaluate(tau)
    # the arc-length path (paths.py: quadrature table + Newton) is an independent computation of the same curve
    np.testing.assert_allclose(np.column_stack([v["X"], v["Y"]]), np.asarray(path.position(s)).reshape(-1, 2),
                               atol=1e-8)
    np.testing.assert_allclose(v["kappa"], np.asarray(path.curvature(s)), atol=1e-6)


def test_coordinate_maps_are_inverse(agile):
    _, base, sm = agile
    rng = np.random.default_rng(3)
    M = 20
    z = np.zeros((M, sm.nx))
    zi = sm.x.index
    z[:, zi("e_n")] = rng.uniform(-1.5, 1.5, M)
    z[:, zi("e_psi")] = rng.uniform(-1.0, 1.0, M)
    z[:, zi("v_rx")] = rng.uniform(2.0, 15.0, M)
    z[:, zi("phi_b")] = rng.uniform(-0.8, 0.8, M)
    z[:, zi("tau")] = np.sort(rng.uniform(0.0, 8.0, M))
    z[:, zi("t")] = np.sort(rng.uniform(0.0, 8.0, M))
    x, t = to_cartesian(sm, z)
    back = from_cartesian(sm, x, z[:, zi("tau")], t)
    np.testing.assert_allclose(back, z, atol=1e-12)  # exact maps: rounding only


def test_spatial_dynamics_are_the_time_dynamics_in_curvilinear_coordinates(agile):
    # d z / d tau must equal (d z / d t) / tau_dot, where dz/dt is the time derivative of the coordinate map along
    # the Cartesian model's motion: checked by a central difference of the map along x + eps f(x) (independent of
    # the closed-form transformation in spatial_model)
    tr, base, sm = agile
    zi = sm.x.index
    rng = np.random.default_rng(5)
    for _ in range(5):
        z = np.zeros(sm.nx)
        z[zi("e_n")], z[zi("e_psi")] = rng.uniform(-1.2, 1.2), rng.uniform(-0.4, 0.4)
        z[zi("v_rx")], z[zi("v_ry")] = rng.uniform(4.0, 12.0), rng.uniform(-0.3, 0.3)
        z[zi("phi_b")], z[zi("dphi_b")], z[zi("sigma")] = rng.uniform(-0.6, 0.6), rng.uniform(-1, 1), 0.05
        z[zi("tau")] = rng.uniform(0.0, 8.0)
        u = np.array([0.2, 0.01, -0.02])
        x, _ = to_cartesian(sm, z[None, :])
        fx = np.asarray(base.rhs(x[0], u)).ravel()
        dz = np.asarray(sm.rhs(z, u)).ravel()
        eps = 1e-5
        zs = []
        for sgn in (-1.0, 1.0):
            xe = x[0] + sgn * eps * fx
            # foot point of the displaced position: Newton on (r - P(tau)) . t(tau) = 0
            tau_e = _foot_point(tr, xe[0], xe[1], z[zi("tau")])
            zs.append(from_cartesian(sm, xe[None, :], [tau_e], [sgn * eps])[0])
        dz_dt = (zs[1] - zs[0]) / (2 * eps)
        tau_dot = dz_dt[zi("tau")]
        # central difference: O(eps^2 |f|^3 |map'''|) ~ 1e-8 relative; rounding eps_mach / eps ~ 1e-11
        np.testing.assert_allclose(dz_dt / tau_dot, dz, rtol=1e-6, atol=1e-7)


def _foot_point(tr, X, Y, tau0):
    """Foot-point parameter of (X, Y) on the curve: Newton with a central-difference derivative."""
    fr = CurveFrame.lissajous(tr)
    tau = tau0
    for _ in range(30):
        h = 1e-6
        g = [((X - v["X"][0]) * v["t_x"][0] + (Y - v["Y"][0]) * v["t_y"][0]) for v in
             (fr.evaluate(tau - h), fr.evaluate(tau), fr.evaluate(tau + h))]
        step = g[1] / ((g[2] - g[0]) / (2 * h))
        tau -= step
        if abs(step) < 1e-14:
            break
    return tau


def test_non_invariant_model_is_rejected():
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    # yaw rate depends on X: not invariant under translations
    xdot = ca.vertcat(x[3] * ca.cos(x[2]), x[3] * ca.sin(x[2]), u[0] * x[0], 0.0)
    md = Model.from_casadi("bad", x, u, xdot, state_names=["X", "Y", "psi", "v_rx"], control_names=["w"])
    tau = ca.SX.sym("tau")
    fr = CurveFrame.from_expression(tau, tau, 0 * tau)
    with pytest.raises(ModelError, match="not invariant"):
        spatial_model(md, fr)
    md2 = Model.from_casadi("nopose", x[:2], u, x[:2], state_names=["a", "b"], control_names=["w"])
    with pytest.raises(ModelError, match="lacks the pose"):
        spatial_model(md2, fr)
