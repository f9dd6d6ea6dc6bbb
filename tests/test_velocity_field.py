"""Velocity-field path following (2.63)-(2.65): the field's properties (Remark 2.6) and a closed-loop run."""

from __future__ import annotations

import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.models import IntegratorOptions, motorcycle
from singletrack.models.ch2_motorcycle import motorcycle_state
from singletrack.mpc.simulation import simulate
from singletrack.mpc.velocity_field import VelocityFieldOptions, VelocityFieldPathFollowing
from singletrack.ocp.paths import eight_2_66 as Eight  # (2.66), tau-parameterized

PLANT = motorcycle(tire="coupled")


def test_field_on_the_path_is_the_path_velocity_and_tau_runs_at_one():
    ctrl = VelocityFieldPathFollowing(PLANT, Eight(), VelocityFieldOptions(beta_1=0.0025, beta_2=100))
    for tau in (0.0, 3.0, 17.5):
        d = Eight().evaluate(tau, 1)
        V, lam1, U = ctrl.field(d[0, 0], d[0, 1], tau)
        assert U == 0.0 and lam1 == 1.0  # Remark 2.6: on the path, tau_dot = 1
        np.testing.assert_allclose(V, d[1], rtol=1e-14)


@pytest.mark.parametrize("error", [0.5, 2.0, 3.0])
def test_field_weights_stay_in_their_ranges_and_point_back(error):
    ctrl = VelocityFieldPathFollowing(PLANT, Eight(), VelocityFieldOptions(beta_1=0.0025, beta_2=100, h=1.0))
    d = Eight().evaluate(0.0, 1)
    V, lam1, U = ctrl.field(d[0, 0], d[0, 1] + error, 0.0)
    assert 0 < lam1 < 1 and 1 < 2 - lam1 < 2  # Remark 2.6
    # Below pi m the error term points back to the path (negative Y component for a +Y error).
    assert V[1] - lam1 * d[1, 1] < 0


def test_no_self_pacing_when_beta_2_is_zero():
    ctrl = VelocityFieldPathFollowing(PLANT, Eight(), VelocityFieldOptions(beta_1=0.0025, beta_2=0.0))
    _, lam1, U = ctrl.field(3.0, 30.0, 0.0)
    assert U > 0 and lam1 == 1.0


def test_closed_loop_runs_and_tau_advances_with_the_time_suspension():
    opts = VelocityFieldOptions(beta_1=0.0025, beta_2=100)
    ctrl = VelocityFieldPathFollowing(PLANT, Eight(), opts)
    x0 = motorcycle_state(X=0.0, Y=40.0, v_rx=8.0)
    ds = simulate(PLANT, ctrl, x0, 5.0, 0.005, control_period=0.02, integrator=IntegratorOptions("rk4", substeps=2))
    assert ds.attrs["termination"] == "completed"
    tau, tau_dot, t = (ds[k].values for k in ("info_tau", "info_tau_dot", "control_time"))
    # tau integrates tau_dot (2.65) with the forward-Euler rule of the controller, exactly.
    np.testing.assert_allclose(np.diff(tau), tau_dot[:-1] * np.diff(t), rtol=1e-12)
    assert np.all((tau_dot > 0) & (tau_dot <= 1))


def test_bad_options_raise():
    with pytest.raises(ConfigError, match="beta_1"):
        VelocityFieldOptions(beta_1=0.0)
    with pytest.raises(ConfigError, match="error_length"):
        VelocityFieldOptions(error_length=-1.0)
