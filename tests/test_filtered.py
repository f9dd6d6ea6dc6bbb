"""`ModelStateFilter` and `FilteredController`: Kalman-filter equivalence, consistency, wiring."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from singletrack.errors import ConfigError, ModelError
from singletrack.models.core import Model
from singletrack.mpc import estimation as es
from singletrack.mpc.controller import Measurement
from singletrack.mpc.filtered import FilteredController, ModelStateFilter, StateFilterOptions

A = np.array([[0.0, 1.0, 0.0], [-4.0, -0.4, 0.5], [0.0, 0.0, -0.1]])
B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
NAMES = ["a", "b", "c"]


def _linear_model():
    """x' = A x + B u (a damped oscillator driven by a slow state)."""
    x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    return Model.from_casadi("lin", x, u, ca.DM(A) @ x + ca.DM(B) @ u, state_names=NAMES,
                             control_names=["u1", "u2"])


def _exact_discretization(T):
    """Zero-order-hold discretization by the matrix exponential (independent of RK4)."""
    M = np.zeros((5, 5))
    M[:3, :3], M[:3, 3:] = A, B
    E = expm(M * T)
    return E[:3, :3], E[:3, 3:]


def _reference_kf(Ad, Bd, Q, R, U, Y, x0, P0):
    """Textbook KF with H = I for x(k) = Ad x(k-1) + Bd u(k-1)."""
    x, P, out = x0.copy(), P0.copy(), []
    for k in range(len(Y)):
        if k:
            x = Ad @ x + Bd @ U[k - 1]
            P = Ad @ P @ Ad.T + Q
        K = P @ np.linalg.inv(P + R)
        x = x + K @ (Y[k] - x)
        P = (np.eye(3) - K) @ P
        out.append((x.copy(), P.copy()))
    return out


def test_filter_on_linear_system_equals_kalman_filter():
    m = _linear_model()
    T, n = 0.02, 300
    opts = StateFilterOptions(period=T, substeps=4, process_std=(("a", 0.1), ("b", 0.5), ("c", 0.05)))
    f = ModelStateFilter(m, {"a": 0.05, "c": 0.02}, opts)  # "b" measured exactly
    rng = np.random.default_rng(3)
    U, Y = rng.normal(size=(n, 2)), rng.normal(size=(n, 3))
    x0 = np.array([0.1, -0.2, 0.3])
    f.reset(0.0, x0)
    got = [f.update(k * T, Y[k], U[k - 1] if k else U[0])[0] for k in range(n)]
    Ad, Bd = _exact_discretization(T)
    R = np.diag([0.05 ** 2, opts.exact_std ** 2, 0.02 ** 2])
    Q = np.diag((np.array([0.1, 0.5, 0.05]) * T) ** 2)
    ref = _reference_kf(Ad, Bd, Q, R, U, Y, x0, R.copy())
    # RK4 with h = 5 ms vs expm: local error ~ (|A| h)^5 / 120 ~ 1e-13 per step; 300 steps through
    # a filter with gain < 1 stay far below 1e-9.
    np.testing.assert_allclose(np.array(got), np.array([r[0] for r in ref]), atol=1e-9)
    np.testing.assert_allclose(f.P, ref[-1][1], atol=1e-12)
    # The exactly measured channel passes through once the time update has added Q: its gain is then
    # P/(P + exact_std^2) = 1 - O(1e-12/P).  (At k = 0 the prior has P0 = R and the gain is 1/2.)
    np.testing.assert_allclose(np.array(got)[1:, 1], Y[1:, 1], atol=1e-6)


def test_filter_is_consistent_and_reduces_the_noise():
    """Simulated truth with the filter's own Q and R: mean NIS within the chi^2 band, error < noise."""
    m = _linear_model()
    T, n = 0.02, 3000
    q = np.array([0.05, 0.2, 0.02])
    r = np.array([0.05, 0.05, 0.05])
    opts = StateFilterOptions(period=T, process_std=tuple(zip(NAMES, q)))
    f = ModelStateFilter(m, dict(zip(NAMES, r)), opts)
    Ad, Bd = _exact_discretization(T)
    rng = np.random.default_rng(0)
    x = np.array([0.2, 0.0, 0.5])
    f.reset(0.0, x + r * rng.normal(size=3), np.diag(r ** 2))
    u_prev = np.zeros(2)
    nis, err, meas = [], [], []
    for k in range(n):
        if k:
            x = Ad @ x + Bd @ u_prev + q * T * rng.normal(size=3)
        y = x + r * rng.normal(size=3)
        xh, v = f.update(k * T, y, u_prev)
        nis.append(v)
        err.append(xh - x)
        meas.append(y - x)
        u_prev = np.array([np.sin(0.01 * k), 0.0])
    lo, hi = es.chi2_band(3, n, level=0.999)  # 99.9 % band of the mean NIS; the draw is fixed by the seed
    assert lo < np.mean(nis) < hi
    # The model carries information between samples: the filtered error is well below the raw noise
    # (the steady-state gain for these Q/R is ~0.3-0.6; a factor 1.2 is a loose margin).
    assert np.sqrt(np.mean(np.square(err))) < np.sqrt(np.mean(np.square(meas))) / 1.2


class _Recorder:
    def __init__(self):
        self.seen, self.reset_at = [], None

    def reset(self, t0, x0):
        self.reset_at = (t0, np.array(x0))

    def step(self, t, y):
        self.seen.append(np.array(y, dtype=float))
        return np.array([0.3, -0.1]), {"status": "ok"}


def test_filtered_controller_feeds_the_filtered_state_and_uses_u_prev():
    m = _linear_model()
    T = 0.02
    est = ModelStateFilter(m, {"a": 0.05, "b": 0.05, "c": 0.05}, StateFilterOptions(period=T))
    twin = ModelStateFilter(m, {"a": 0.05, "b": 0.05, "c": 0.05}, StateFilterOptions(period=T))
    rec = _Recorder()
    c = FilteredController(rec, est)
    x0 = np.array([0.1, 0.0, 0.2])
    c.reset(0.0, x0)
    twin.reset(0.0, x0)
    assert rec.reset_at[0] == 0.0 and np.array_equal(rec.reset_at[1], x0)
    rng = np.random.default_rng(5)
    for k in range(5):
        y = Measurement(k * T, x0 + 0.05 * rng.normal(size=3), {}, np.array([0.7, 0.2]), NAMES)
        u, info = c.step(k * T, y)
        expect, _ = twin.update(k * T, y.x, y.u_prev)  # the applied control of the Measurement, not u
        np.testing.assert_allclose(rec.seen[-1], expect, rtol=0, atol=1e-14)  # same arithmetic
        assert info["status"] == "ok" and np.isfinite(info["filter_nis"]) and info["filter_correction"] >= 0
    np.testing.assert_array_equal(u, [0.3, -0.1])


def test_validation_errors():
    m = _linear_model()
    with pytest.raises(ConfigError):
        StateFilterOptions(period=0.0)
    with pytest.raises(ConfigError):
        StateFilterOptions(substeps=0)
    with pytest.raises(ConfigError):
        StateFilterOptions(process_std=(("a", -1.0),))
    with pytest.raises(ConfigError):
        ModelStateFilter(m, {"a": 0.1}, StateFilterOptions(process_std=(("nope", 1.0),)))
    with pytest.raises(ConfigError):
        ModelStateFilter(m, {"a": float("nan")})
    with pytest.raises(ModelError):
        ModelStateFilter(m, {"a": 0.1}).update(0.0, np.zeros(3), np.zeros(2))
    with pytest.raises(ConfigError):
        FilteredController(object(), ModelStateFilter(m, {"a": 0.1}))


@pytest.mark.slow
def test_filtered_nmpc_survives_three_times_the_noise():
    """eight-tracking, noise x3, seed 0 (the NMPC without the filter falls at 3.55 s): completes."""
    from singletrack.analysis import compare as C
    from singletrack.analysis.compare import runner
    from singletrack.mpc.nmpc import NMPCTracking

    orig = runner._make_controller

    def make(kind, scenario, plant, reference, options):
        ctrl = orig(kind, scenario, plant, reference, options)
        if kind == "nmpc" and isinstance(ctrl, NMPCTracking):
            from singletrack.mpc.simulation import MeasurementNoise
            ctrl = FilteredController(ctrl, ModelStateFilter(
                ctrl.model, dict(MeasurementNoise.dissertation(ctrl.model).std), p=ctrl.p))
        return ctrl

    mp = pytest.MonkeyPatch()
    mp.setattr(runner, "_make_controller", make)
    try:
        case = next(c for c in C.ROBUSTNESS_CASES if c.name == "noise-x3")
        m = C.run_case("eight-tracking", "nmpc", case, seed=0, t_final=6.0).metrics
    finally:
        mp.undo()
    assert m["success"], m["success_reason"]
    assert m["max_position_error_m"] < 0.5  # the nominal NMPC's max error is ~0.18 m; 0.5 m is a loose bound
