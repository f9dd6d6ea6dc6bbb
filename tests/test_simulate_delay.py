"""The measurement delay of `singletrack.mpc.simulation.simulate`, against analytic toy-model solutions.

Toy plant: a clock ``x' = 1`` with an input-driven ramp ``r' = u`` and the output
``y_u = u`` (what was applied over the previous step).  With the clock the
delayed measurement is known exactly: the sensor delivers ``max(t_k - D, 0)`` at
``t_k``.  Tolerances: the clock is integrated by RK4 exactly (a polynomial of
degree 1), so only round-off of sums of ``dt`` remains, ~1e-15 per step.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from singletrack.errors import ConfigError
from singletrack.models.core import Model
from singletrack.mpc.controller import ConstantControl
from singletrack.mpc.simulation import Disturbance, MeasurementNoise, simulate

# Round-off of t = k*dt accumulated by the plant step over <= 1000 steps (each ~1e-16 relative).
ROUNDOFF = 1e-12


def clock_model() -> Model:
    """x' = 1 (a clock, s); r' = u; output y_u = u (the control the sensor sees)."""
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    return Model.from_casadi(
        "clock", x, u, ca.vertcat(1.0, u[0]),
        state_names=["clock", "ramp"], control_names=["u"],
        state_units=["s", "m"], control_units=["m/s"],
        outputs={"y_u": (u[0], "m/s")},
    )


class Recorder:
    """Returns u = t_k (the call time) and records what it measured."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, float, float, float, float]] = []

    def reset(self, t0, x0) -> None:
        self.rows = []

    def step(self, t, y):
        self.rows.append((t, y.t, y["clock"], y["y_u"], float(y.u_prev[0])))
        return np.array([t]), {}


@pytest.mark.parametrize("delay_steps", [1, 4, 7])
def test_delayed_state_is_the_clock_shifted_by_the_delay(delay_steps):
    dt, period = 0.005, 0.02
    delay = delay_steps * dt
    rec = Recorder()
    simulate(clock_model(), rec, [0.0, 0.0], 0.5, dt, control_period=period, measurement_delay=delay,
             u_init=[-1.0])
    t = np.array([r[0] for r in rec.rows])
    expected = np.maximum(t - delay, 0.0)
    np.testing.assert_allclose([r[2] for r in rec.rows], expected, atol=ROUNDOFF)
    # The Measurement's time stamp is the sampling time of what it carries.
    np.testing.assert_allclose([r[1] for r in rec.rows], expected, atol=ROUNDOFF)
    # The output is sampled with the control applied just before the delayed sample: the command
    # issued at the last control instant <= t - D - dt (u = call time), or u_init before t0 + D.
    for tk, _, _, y_u, u_prev in rec.rows:
        ts = tk - delay - dt  # the step whose control the sensor saw
        want = -1.0 if ts < -ROUNDOFF else period * math.floor(ts / period + 1e-9)
        assert y_u == pytest.approx(want, abs=ROUNDOFF)
        # u_prev is not delayed: the controller knows what it applied last step.
        assert u_prev == pytest.approx(-1.0 if tk == 0 else tk - period, abs=ROUNDOFF)


def test_zero_delay_is_bit_identical_to_no_delay_and_noise_sequence_is_unchanged():
    plant = clock_model()
    noise = MeasurementNoise({"clock": 0.1})
    a = simulate(plant, ConstantControl([0.3]), [0.0, 0.0], 0.2, 0.005, control_period=0.02, noise=noise, seed=3)
    b = simulate(plant, ConstantControl([0.3]), [0.0, 0.0], 0.2, 0.005, control_period=0.02, noise=noise, seed=3,
                 measurement_delay=0.0)
    np.testing.assert_array_equal(a["meas_clock"].values, b["meas_clock"].values)
    np.testing.assert_array_equal(a["ramp"].values, b["ramp"].values)
    # With a delay the same draws are added to the delayed samples: measured - delivered = same noise.
    d = 0.01
    c = simulate(plant, ConstantControl([0.3]), [0.0, 0.0], 0.2, 0.005, control_period=0.02, noise=noise, seed=3,
                 measurement_delay=d)
    tc = c["control_time"].values
    noise_a = a["meas_clock"].values - tc
    noise_c = c["meas_clock"].values - np.maximum(tc - d, 0.0)
    np.testing.assert_allclose(noise_c, noise_a, atol=ROUNDOFF)
    assert c.attrs["measurement_delay"] == d and a.attrs["measurement_delay"] == 0.0


def test_delay_with_control_disturbance_measures_what_the_plant_got():
    dist = Disturbance(control=lambda t, x: np.array([10.0]))
    rec = Recorder()
    simulate(clock_model(), rec, [0.0, 0.0], 0.1, 0.005, control_period=0.005, measurement_delay=0.01,
             disturbance=dist, u_init=[0.0])
    # Call k sees y_u = command of call k-3 (delay 2 steps + 1) plus the disturbance.
    for k, (tk, _, _, y_u, _) in enumerate(rec.rows):
        if k >= 3:
            assert y_u == pytest.approx(rec.rows[k - 3][0] + 10.0, abs=ROUNDOFF)
        else:
            assert y_u == 0.0  # before t0 + delay: the sensor holds u_init's sample (no disturbance yet)


def test_a_delay_destabilizes_a_loop_as_the_delayed_difference_equation_predicts():
    """x' = u, u = -k x_meas: with a delay of n periods, x_{j+1} = x_j - k T x_{j-n} (exact ZOH)."""
    x = ca.SX.sym("x", 1)
    u = ca.SX.sym("u", 1)
    plant = Model.from_casadi("integrator", x, u, u, state_names=["q"], control_names=["v"],
                              state_units=["m"], control_units=["m/s"])

    class P:
        def reset(self, t0, x0):
            pass

        def step(self, t, y):
            return np.array([-8.0 * y["q"]]), {}

    T, n = 0.02, 3
    ds = simulate(plant, P(), [1.0], 1.0, T, control_period=T, measurement_delay=n * T)
    q = ds["q"].values
    ref = [1.0]
    for j in range(len(q) - 1):
        ref.append(ref[j] - 8.0 * T * ref[max(j - n, 0)])
    np.testing.assert_allclose(q, ref, rtol=1e-12, atol=1e-12)  # RK4 is exact for x' = const
    undelayed = simulate(plant, P(), [1.0], 1.0, T, control_period=T)["q"].values
    assert np.all(undelayed > 0) and np.any(q < 0)  # the delay makes the response overshoot


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf"), 0.0123, "x"])
def test_bad_delay_raises(bad):
    with pytest.raises(ConfigError, match="measurement_delay"):
        simulate(clock_model(), ConstantControl([0.0]), [0.0, 0.0], 0.1, 0.005, measurement_delay=bad)
