"""The Model abstraction: construction, named access, batched evaluation, discretizers, validation."""

from __future__ import annotations

import doctest

import casadi as ca
import numpy as np
import pytest

import singletrack.models.core as core
from singletrack.errors import ConfigError, ModelError
from singletrack.models.core import IntegratorOptions, Mirror, Model


def _oscillator():
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("k")
    outputs = {
        "energy": (0.5 * x[1] ** 2 + 0.5 * p * x[0] ** 2, "J"),
        "pair": (x, "1"),
        "block": (ca.vertcat(ca.horzcat(x[0], 1, 2), ca.horzcat(3, x[1], u)), "1"),
    }
    return Model.from_casadi("osc", x, u, ca.vertcat(x[1], -p * x[0] + u), p, state_names=["q", "qdot"],
                             control_names=["F"], parameter_names=["k"], p_default=[4.0],
                             state_units=["m", "m/s"], outputs=outputs, mirror=Mirror((-1.0, -1.0), (-1.0,)))


def test_docstring_examples():
    assert doctest.testmod(core).failed == 0


def test_named_access_and_batches():
    m = _oscillator()
    assert m.state_names == ("q", "qdot") and m.x["qdot"].index == 1 and m.x["qdot"].unit == "m/s"
    xs = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    np.testing.assert_array_equal(m.rhs(xs, [0.5]), np.array([[2, -3.5], [4, -11.5], [6, -19.5]]))
    out = m.outputs(xs, [7.0])
    assert out["energy"].shape == (3,) and out["pair"].shape == (3, 2) and out["block"].shape == (3, 2, 3)
    np.testing.assert_array_equal(out["block"][1], [[3, 1, 2], [3, 4, 7]])
    np.testing.assert_array_equal(m.output("block", [3.0, 4.0], [7.0]), out["block"][1])
    assert m.parameters(k=9.0)[0] == 9.0


def test_discretizers_agree_with_the_exact_flow():
    m = _oscillator()
    dt, omega = 0.1, 2.0
    exact = np.array([np.cos(omega * dt), -omega * np.sin(omega * dt)])
    rk4 = np.array(m.discretize(dt, IntegratorOptions("rk4", substeps=4))([1, 0], 0, 4)).ravel()
    cvodes = np.array(m.discretize(dt, IntegratorOptions("cvodes"))([1, 0], 0, 4)).ravel()
    # RK4 local error ~ (omega h)^5/120 per substep: (0.05)^5/120 * 4 steps = 1e-8.
    np.testing.assert_allclose(rk4, exact, atol=2e-8)
    # CVODES at 1e-10 tolerances.
    np.testing.assert_allclose(cvodes, exact, atol=1e-8)


def test_validation_errors():
    m = _oscillator()
    with pytest.raises(ModelError, match=r"x has shape \(3,\), expected \(2,\) or \(N, 2\)"):
        m.rhs(np.zeros(3), [0.0])
    with pytest.raises(ModelError, match="unknown state 'r'"):
        m.x["r"]
    with pytest.raises(ModelError, match="unknown output"):
        m.output("power", [0, 0], [0])
    with pytest.raises(ConfigError, match="method"):
        IntegratorOptions(method="euler")
    with pytest.raises(ConfigError, match="dt"):
        m.discretize(0.0)
    with pytest.raises(ModelError, match="Mirror"):
        Mirror((1.0, 0.5), (1.0,))
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    with pytest.raises(ModelError, match="duplicate names"):
        Model.from_casadi("d", x, u, x, state_names=["a", "a"], control_names=["c"])
    with pytest.raises(ModelError, match="unknown symbols"):
        Model.from_casadi("d", x, u, x + ca.SX.sym("w"), state_names=["a", "b"], control_names=["c"])
    with pytest.raises(ModelError, match="2 names given for a vector of size 1"):
        Model.from_casadi("d", x, u, x, state_names=["a", "b"], control_names=["c", "e"])
