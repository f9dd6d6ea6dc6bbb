"""Closed-loop simulator, controllers, results I/O and plots, on toy models with known solutions.

Every tolerance below is derived from the integrator's error order, from
round-off, or from a stated statistical confidence.
"""

from __future__ import annotations

import math
import os
import warnings

import casadi as ca
import numpy as np
import pytest
import scipy.linalg
import scipy.stats
import xarray as xr

from singletrack.analysis.io import load_dataset, load_json, save_dataset, save_json
from singletrack.analysis.plots import plot_timeseries, plot_xy
from singletrack.errors import ConfigError, ModelError
from singletrack.models.core import IntegratorOptions, Model
from singletrack.mpc.controller import ConstantControl, Controller, FeedForward, Measurement
from singletrack.mpc.simulation import (
    Disturbance,
    MeasurementNoise,
    SimulationWarning,
    Termination,
    simulate,
)

DEG = math.pi / 180.0


# --------------------------------------------------------------------------- toy models
def oscillator() -> Model:
    """q'' = -q + force (unit mass and stiffness)."""
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    return Model.from_casadi(
        "oscillator", x, u, ca.vertcat(x[1], -x[0] + u[0]),
        state_names=["q", "qdot"], control_names=["force"],
        state_units=["m", "m/s"], control_units=["N"],
        outputs={"energy": (0.5 * (x[0] ** 2 + x[1] ** 2), "J"), "acc": (-x[0] + u[0], "m/s^2")},
    )


def double_integrator() -> Model:
    """pos'' = force."""
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    return Model.from_casadi(
        "double_integrator", x, u, ca.vertcat(x[1], u[0]),
        state_names=["pos", "vel"], control_names=["force"],
        state_units=["m", "m/s"], control_units=["m/s^2"],
    )


def sensor_toy() -> Model:
    """States named like the motorcycle's, so `MeasurementNoise.dissertation` has something to map.

    v_rx' = u, the rest constant; output a_x = 0.1*phi_b (depends on x only, so
    its measured-minus-true is pure noise whatever the control did).
    """
    x = ca.SX.sym("x", 5)
    u = ca.SX.sym("u", 1)
    xdot = ca.vertcat(u[0], 0, 0, 0, 0)
    return Model.from_casadi(
        "sensor_toy", x, u, xdot,
        state_names=["v_rx", "v_ry", "phi_b", "psi", "omega"], control_names=["a_cmd"],
        state_units=["m/s", "m/s", "rad", "rad", "rad/s"], control_units=["m/s^2"],
        outputs={"a_x": (0.1 * x[2], "m/s^2")},
    )


class PD:
    """u = -kp*pos - kd*vel from the measured state."""

    def __init__(self, kp: float, kd: float) -> None:
        self.kp, self.kd = kp, kd

    def reset(self, t0, x0) -> None:
        self.calls = 0

    def step(self, t, y):
        self.calls += 1
        x = np.asarray(y)
        return np.array([-self.kp * x[0] - self.kd * x[1]]), {"iterations": self.calls, "status": "ok"}


class Recorder:
    """Returns a fixed control and records every measurement it is given."""

    def __init__(self, u: float = 0.0) -> None:
        self.u = u

    def reset(self, t0, x0) -> None:
        self.seen: list[Measurement] = []

    def step(self, t, y):
        self.seen.append(y)
        return np.array([self.u]), {}


class NaNAfter:
    """Returns NaN from t_bad on."""

    def __init__(self, t_bad: float) -> None:
        self.t_bad = t_bad

    def reset(self, t0, x0) -> None:
        pass

    def step(self, t, y):
        return np.array([np.nan if t >= self.t_bad - 1e-12 else 0.0]), {}


# --------------------------------------------------------------------------- (a) open loop, analytic
def test_open_loop_oscillator_matches_cos_to_rk4_order():
    """FeedForward(0): q = cos t, qdot = -sin t.

    For y' = i y, one RK4 step multiplies by R(ih) with |R| = 1 - h^6/144 + O(h^8)
    and arg R = h - h^5/120 + O(h^7). Over T the error is therefore bounded by
    T*h^4/120 (phase) + T*h^5/144 (amplitude) to leading order; we allow 1.5x
    that for the higher-order terms. Halving h must divide the error by ~2^4.
    """
    model = oscillator()
    T = 10.0
    errs = []
    for h in (0.02, 0.01):
        ds = simulate(model, FeedForward(lambda t: np.zeros(1)), [1.0, 0.0], T, h)
        t = ds.time.values
        err = max(np.max(np.abs(ds.q.values - np.cos(t))), np.max(np.abs(ds.qdot.values + np.sin(t))))
        bound = T * h**4 / 120 + T * h**5 / 144
        assert err <= 1.5 * bound, (h, err, bound)
        errs.append(err)
        assert ds.attrs["termination"] == "completed"
        assert ds.sizes["time"] == round(T / h) + 1
        np.testing.assert_allclose(ds.time.values, h * np.arange(ds.sizes["time"]), rtol=0, atol=1e-12)
        # energy output is evaluated for the whole trajectory: RK4 loses h^6/144 per step in |R|^2 terms
        assert np.max(np.abs(ds.energy.values - 0.5)) <= 2 * T / h * h**6 / 144
    ratio = errs[0] / errs[1]
    assert 14.0 < ratio < 18.0, ratio  # 2^4 = 16 up to the O(h^6) terms


def test_open_loop_oscillator_cvodes():
    """CVODES at abstol = reltol = 1e-10 over 200 restarts: global error well under 1e-7."""
    model = oscillator()
    ds = simulate(model, ConstantControl([0.0]), [1.0, 0.0], 2.0, 0.01,
                  integrator=IntegratorOptions(method="cvodes"))
    assert np.max(np.abs(ds.q.values - np.cos(ds.time.values))) < 1e-7
    assert "cvodes" in ds.attrs["integrator"]


# --------------------------------------------------------------------------- (b) sample-and-hold vs exact ZOH
def test_pd_sample_and_hold_matches_exact_zoh_discretization():
    """Double integrator + PD every 5*dt against expm of the ZOH system.

    With a constant control the double integrator's solution is a quadratic in
    t, which RK4 integrates exactly, so simulator and expm agree to round-off:
    we allow 1e-11 relative to the state scale (about 100 eps per step x 400 steps).
    """
    model = double_integrator()
    dt, m, T = 0.01, 5, 4.0
    kp, kd = 4.0, 2.0
    x0 = np.array([1.0, -0.5])
    ds = simulate(model, PD(kp, kd), x0, T, dt, control_period=m * dt)

    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])

    def zoh(tau):
        E = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 3))]]) * tau)
        return E[:2, :2], E[:2, 2:]

    n = round(T / dt)
    X = np.zeros((n + 1, 2))
    U = np.zeros(n + 1)
    X[0] = x0
    steps = [zoh(i * dt) for i in range(m + 1)]
    xk = x0.copy()
    for j in range(n // m):
        uk = -kp * xk[0] - kd * xk[1]
        for i in range(1, m + 1):
            Ad, Bd = steps[i]
            X[j * m + i] = Ad @ xk + Bd[:, 0] * uk
            U[j * m + i - 1] = uk
        xk = X[(j + 1) * m]
    U[n] = U[n - 1]  # the last sample repeats the held control

    scale = np.max(np.abs(X))
    np.testing.assert_allclose(ds[["pos", "vel"]].to_array().values.T, X, rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(ds.force.values, U, rtol=0, atol=1e-11 * scale * (kp + kd))
    # Controller ran once per control period, on the control grid, which is a subset of the time grid;
    # not at the final sample, whose control would act after the run.
    assert ds.sizes["control_time"] == n // m
    np.testing.assert_array_equal(ds.control_time.values, ds.time.values[:-1:m])
    np.testing.assert_array_equal(ds.info_iterations.values, np.arange(1, n // m + 1))
    assert ds.info_iterations.dtype == np.int64
    assert list(ds.info_status.values) == ["ok"] * (n // m)
    # The control is piecewise constant over each period.
    u = ds.force.values[:-1].reshape(-1, m)
    assert np.all(u == u[:, :1])


# --------------------------------------------------------------------------- (c) noise
def test_dissertation_noise_mapping():
    model = sensor_toy()
    noise = MeasurementNoise.dissertation(model)
    assert noise.as_dict() == pytest.approx(
        {"v_rx": 0.02, "v_ry": 0.02, "a_x": 0.005, "phi_b": 0.3 * DEG, "psi": 0.6 * DEG}, rel=1e-15
    )
    assert "omega" not in noise.as_dict()  # angular rates are not in the text's list
    tripled = noise.scaled(3)
    for name, s in noise.as_dict().items():
        assert tripled.as_dict()[name] == pytest.approx(3 * s, rel=1e-15)
    assert hash(noise) == hash(MeasurementNoise.dissertation(model))  # frozen, hashable
    with pytest.raises(ConfigError, match="finite >= 0"):
        MeasurementNoise({"v_rx": -1.0})
    with pytest.raises(ConfigError, match="unknown variables"):
        simulate(model, ConstantControl([0.0]), np.zeros(5), 0.1, 0.01, noise=MeasurementNoise({"bogus": 0.1}))


def test_noise_statistics_and_reproducibility():
    """Sample std of meas - true matches the spec within the 99.9% chi-square interval.

    With n iid N(0, s^2) samples, (n-1) S^2 / s^2 ~ chi2(n-1): each of the five
    noisy variables falls outside [ppf(0.0005), ppf(0.9995)] with probability
    1e-3 (<= 0.5% for all five). The mean must lie within 3.29 s / sqrt(n)
    (two-sided 99.9%). The seed is fixed, so the test is deterministic; the
    confidence says how unlikely a correct simulator would be to fail it.
    """
    model = sensor_toy()
    noise = MeasurementNoise.dissertation(model)
    x0 = np.array([5.0, 0.1, 0.05, 0.3, 0.0])
    rec = Recorder(u=0.2)
    ds = simulate(model, rec, x0, 6.0, 0.001, noise=noise, seed=7)
    n = ds.sizes["control_time"]
    assert n == 6000
    lo = scipy.stats.chi2.ppf(0.0005, n - 1) / (n - 1)
    hi = scipy.stats.chi2.ppf(0.9995, n - 1) / (n - 1)
    truth = ds.sel(time=ds.control_time)
    for name, s in noise.as_dict().items():
        true_vals = truth[name].values
        if name == "a_x":  # output measured as h(x_k, u_{k-1}); a_x depends on x only
            true_vals = 0.1 * truth["phi_b"].values
        err = ds[f"meas_{name}"].values - true_vals
        var_ratio = np.var(err, ddof=1) / s**2
        assert lo <= var_ratio <= hi, (name, var_ratio, lo, hi)
        assert abs(err.mean()) <= 3.29 * s / math.sqrt(n), name
        assert ds[f"meas_{name}"].attrs["noise_std"] == pytest.approx(s)
    assert "meas_omega" not in ds  # no noise -> no measured copy; the controller sees the truth
    # What the controller received is exactly what the dataset records.
    seen_phi = np.array([y["phi_b"] for y in rec.seen])
    np.testing.assert_array_equal(seen_phi, ds.meas_phi_b.values)
    np.testing.assert_array_equal(np.array([y.x[0] for y in rec.seen]), ds.meas_v_rx.values)
    np.testing.assert_array_equal(np.array([y["a_x"] for y in rec.seen]), ds.meas_a_x.values)
    np.testing.assert_array_equal(np.array([y["omega"] for y in rec.seen]), truth["omega"].values)

    def noise_of(d):
        return {k: d[f"meas_{k}"].values - d.sel(time=d.control_time)[k].values for k in ("v_rx", "phi_b", "psi")}

    # Same seed, different controller (different trajectory): identical noise sequence.
    other = simulate(model, ConstantControl([-1.0]), x0, 6.0, 0.001, noise=noise, seed=7)
    assert not np.allclose(other.v_rx.values, ds.v_rx.values)
    a, b = noise_of(ds), noise_of(other)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-12)
    # Different seed: different noise.
    c = noise_of(simulate(model, ConstantControl([0.2]), x0, 6.0, 0.001, noise=noise, seed=8))
    assert not np.allclose(a["phi_b"], c["phi_b"])
    assert ds.attrs["seed"] == 7 and "phi_b" in ds.attrs["noise"]


# --------------------------------------------------------------------------- (d) NaN and early stops
def test_nan_control_stops_and_reports():
    model = oscillator()
    with pytest.warns(SimulationWarning, match="non-finite force"):
        ds = simulate(model, NaNAfter(0.5), [1.0, 0.0], 2.0, 0.01, control_period=0.05)
    assert ds.attrs["termination"] == Termination.NAN_CONTROL.value == "nan_control"
    assert ds.attrs["termination_detail"] == "force"
    assert ds.attrs["termination_time"] == pytest.approx(0.5, abs=1e-12)
    assert ds.time.values[-1] == pytest.approx(0.5, abs=1e-12)
    assert np.all(np.isfinite(ds.q.values)) and np.all(np.isfinite(ds.force.values))
    assert np.isnan(ds.cmd_force.values[-1]) and ds.control_time.values[-1] == pytest.approx(0.5)
    # what was simulated before the NaN is unchanged
    ref = simulate(model, ConstantControl([0.0]), [1.0, 0.0], 0.5, 0.01)
    np.testing.assert_array_equal(ds.q.values, ref.q.values)


def test_overflowing_plant_stops_and_reports():
    """x' = x^2, x(0) = 1 blows up at t = 1; RK4 overflows to inf close to that."""
    x = ca.SX.sym("x", 1)
    u = ca.SX.sym("u", 1)
    model = Model.from_casadi("blowup", x, u, x**2 + u, state_names=["z"], control_names=["w"])
    with pytest.warns(SimulationWarning, match="non-finite in z"):
        ds = simulate(model, ConstantControl([0.0]), [1.0], 3.0, 0.01)
    assert ds.attrs["termination"] == "nan_state"
    assert ds.attrs["termination_detail"] == "z"
    assert np.all(np.isfinite(ds.z.values))
    assert 0.9 < ds.time.values[-1] < 1.2
    assert ds.attrs["termination_time"] == pytest.approx(ds.time.values[-1] + 0.01)


def test_nonfinite_x0_is_reported_not_simulated():
    model = oscillator()
    with pytest.warns(SimulationWarning, match="x0 is not finite in qdot"):
        ds = simulate(model, ConstantControl([0.0]), [0.0, np.inf], 1.0, 0.1)
    assert ds.attrs["termination"] == "nan_state" and ds.sizes["time"] == 1
    assert ds.sizes["control_time"] == 0


def test_stop_when_records_reason():
    model = oscillator()

    def fell(t, x):
        return "q below 0" if x[0] < 0 else None

    with warnings.catch_warnings():
        warnings.simplefilter("error", SimulationWarning)  # a requested stop is not a warning
        ds = simulate(model, ConstantControl([0.0]), [1.0, 0.0], 5.0, 0.01, stop_when=fell)
    assert ds.attrs["termination"] == "stop_when" and ds.attrs["termination_detail"] == "q below 0"
    assert ds.q.values[-1] < 0 <= ds.q.values[-2]
    assert abs(ds.time.values[-1] - math.pi / 2) <= 0.01


# --------------------------------------------------------------------------- limits, disturbances, feed-forward
def test_actuator_limits_clip_and_count():
    model = double_integrator()
    ds = simulate(model, PD(100.0, 0.0), [1.0, 0.0], 1.0, 0.01, control_period=0.02,
                  actuator_limits={"force": (-2.0, 2.0)})
    assert np.all(np.abs(ds.force.values) <= 2.0)
    clipped = ds.clipped_force.values
    assert clipped.dtype == bool and clipped.any()
    np.testing.assert_array_equal(clipped, np.abs(ds.cmd_force.values) > 2.0)
    assert f'"force": {int(clipped.sum())}' in ds.attrs["clip_counts"]
    with pytest.raises(ConfigError, match="unknown control 'thrust'"):
        simulate(model, PD(1, 1), [1.0, 0.0], 1.0, 0.01, actuator_limits={"thrust": (-1, 1)})
    with pytest.raises(ConfigError, match="lo <= hi"):
        simulate(model, PD(1, 1), [1.0, 0.0], 1.0, 0.01, actuator_limits={"force": (1, -1)})


def test_disturbances_are_additive_and_exact_for_quadratics():
    """Constant xdot or control disturbance c on a resting double integrator: pos = c t^2 / 2 (RK4-exact)."""
    model = double_integrator()
    c = 0.3
    for dist in (Disturbance(state=lambda t, x: [0.0, c]), Disturbance(control=lambda t, x: [c])):
        ds = simulate(model, ConstantControl([0.0]), [0.0, 0.0], 2.0, 0.01, disturbance=dist)
        t = ds.time.values
        np.testing.assert_allclose(ds.pos.values, 0.5 * c * t**2, rtol=0, atol=1e-13)
        np.testing.assert_allclose(ds.force.values, 0.0)  # the applied control excludes the disturbance
    assert np.all(ds.dist_u_force.values == c)
    with pytest.raises(ConfigError, match="Disturbance"):
        simulate(model, ConstantControl([0.0]), [0.0, 0.0], 1.0, 0.1, disturbance=lambda t, x: [0.0, 1.0])


def test_feedforward_table_zoh_and_linear():
    model = double_integrator()
    t_grid = np.array([0.0, 0.5, 1.0])
    ff = FeedForward((t_grid, np.array([1.0, -1.0])), interpolation="zoh")  # interval table: 2 rows, 3 times
    ds = simulate(model, ff, [0.0, 0.0], 1.0, 0.1)
    np.testing.assert_array_equal(ds.force.values, [1.0] * 5 + [-1.0] * 6)
    lin = FeedForward((t_grid, np.array([[0.0], [1.0], [0.0]])), interpolation="linear")
    np.testing.assert_allclose([lin(0.25)[0], lin(0.75)[0], lin(2.0)[0]], [0.5, 0.5, 0.0])
    assert lin.step(2.0)[1]["extrapolated"] is True
    with pytest.raises(ConfigError, match="strictly increasing"):
        FeedForward(([0.0, 0.0], [1.0, 2.0]))
    with pytest.raises(ConfigError, match="interpolation"):
        FeedForward(lambda t: [0.0], interpolation="cubic")
    assert isinstance(ff, Controller) and isinstance(ConstantControl([1.0]), Controller)


# --------------------------------------------------------------------------- (e) bad input
def test_bad_inputs_raise_with_clear_messages():
    model = oscillator()
    cc = ConstantControl([0.0])
    with pytest.raises(ModelError, match=r"x0 has shape \(3,\), expected \(2,\)"):
        simulate(model, cc, [1.0, 0.0, 0.0], 1.0, 0.1)
    with pytest.raises(ModelError, match=r"missing states \['qdot'\]"):
        simulate(model, cc, {"q": 1.0}, 1.0, 0.1)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="t_final"):
            simulate(model, cc, [1.0, 0.0], bad, 0.1)
        with pytest.raises(ConfigError, match="dt"):
            simulate(model, cc, [1.0, 0.0], 1.0, bad)
    with pytest.raises(ConfigError, match="shorter than dt"):
        simulate(model, cc, [1.0, 0.0], 0.05, 0.1)
    with pytest.raises(ModelError, match=r"returned u of shape \(2,\), expected \(1,\)"):
        simulate(model, ConstantControl([0.0, 1.0]), [1.0, 0.0], 1.0, 0.1)
    with pytest.raises(ConfigError, match="does not implement Controller"):
        simulate(model, object(), [1.0, 0.0], 1.0, 0.1)
    with pytest.raises(ConfigError, match="seed"):
        simulate(model, cc, [1.0, 0.0], 1.0, 0.1, seed=-1)
    with pytest.raises(ConfigError, match="IntegratorOptions"):
        simulate(model, cc, [1.0, 0.0], 1.0, 0.1, integrator="rk4")

    class BadInfo:
        def reset(self, t0, x0):
            pass

        def step(self, t, y):
            return np.zeros(1)

    with pytest.raises(ConfigError, match=r"tuple \(u, info\)"):
        simulate(model, BadInfo(), [1.0, 0.0], 1.0, 0.1)


# --------------------------------------------------------------------------- (g) control period
@pytest.mark.parametrize("factor", [2.5, 0.5, 1.0001])
def test_control_period_not_multiple_of_dt_raises(factor):
    with pytest.raises(ConfigError, match="not an integer multiple of dt"):
        simulate(oscillator(), ConstantControl([0.0]), [1.0, 0.0], 1.0, 0.01, control_period=factor * 0.01)


def test_control_period_multiple_with_rounding_is_accepted():
    ds = simulate(oscillator(), ConstantControl([0.0]), [1.0, 0.0], 0.3, 0.1, control_period=0.3)
    assert ds.sizes["time"] == 4 and ds.sizes["control_time"] == 1  # 0.3/0.1 = 2.9999999999999996


# --------------------------------------------------------------------------- (f) I/O
def _rich_dataset() -> xr.Dataset:
    class Info:
        def reset(self, t0, x0):
            self.n = 0

        def step(self, t, y):
            self.n += 1
            info = {"status": "ok" if self.n % 2 else "max_iter", "iterations": self.n, "converged": self.n % 3 > 0,
                    "solve_time": 1e-3 * self.n, "trajectory": np.zeros(3)}
            if self.n % 4 == 0:
                del info["solve_time"]
            return np.array([-np.asarray(y)[1]]), info

    model = sensor_toy()
    return simulate(model, Info(), [1.0, 0.0, 0.01, 0.0, 0.0], 0.5, 0.01, control_period=0.02,
                    noise=MeasurementNoise.dissertation(model), actuator_limits={"a_cmd": (-0.5, 0.5)})


def test_dataset_roundtrip_is_identical_and_atomic(tmp_path):
    ds = _rich_dataset()
    assert np.isnan(ds.info_solve_time.values[3])  # missing key -> NaN
    assert ds.info_converged.dtype == bool and ds.info_iterations.dtype == np.int64
    assert "trajectory" in ds.attrs["info_skipped"]
    path = tmp_path / "runs" / "sim.nc"
    save_dataset(ds, path)
    back = load_dataset(path)
    xr.testing.assert_identical(back, ds)
    for name in ds.variables:
        assert back[name].dtype == ds[name].dtype, name
    assert ds.attrs == back.attrs
    assert sorted(os.listdir(path.parent)) == ["sim.nc"]  # no temp file left

    # A crash during the write leaves the previous file intact and no temp file.
    before = path.read_bytes()

    def crash(self, target, *args, **kwargs):
        with open(target, "wb") as fh:
            fh.write(b"half-written")
        raise RuntimeError("simulated crash")

    mp = pytest.MonkeyPatch()
    mp.setattr(xr.Dataset, "to_netcdf", crash)
    try:
        with pytest.raises(RuntimeError, match="simulated crash"):
            save_dataset(ds.isel(time=slice(0, 3)), path)
    finally:
        mp.undo()
    assert path.read_bytes() == before
    assert sorted(os.listdir(path.parent)) == ["sim.nc"]


def test_netcdf_unsafe_attributes_are_converted(tmp_path):
    ds = xr.Dataset({"a": ("time", np.arange(3.0), {"flag": True, "meta": {"k": [1, 2]}})},
                    attrs={"ok": False, "opts": {"x": 1.5}, "none": None, "names": ["a", "b"]})
    save_dataset(ds, tmp_path / "d.nc")
    back = load_dataset(tmp_path / "d.nc")
    assert back.attrs["ok"] == "false" and back.attrs["opts"] == '{"x": 1.5}' and back.attrs["none"] == "null"
    assert back.attrs["names"] == '["a", "b"]' and back.a.attrs["flag"] == "true"
    assert ds.attrs["ok"] is False and ds.a.attrs["flag"] is True  # the caller's dataset is not modified


def test_json_roundtrip_numpy_safe(tmp_path):
    obj = {"a": np.float64(1.5), "b": np.arange(3), "c": float("nan"), "d": Termination.COMPLETED,
           "e": (np.int32(2), np.bool_(True)), "f": MeasurementNoise({"phi_b": 0.1})}
    path = save_json(obj, tmp_path / "r.json")
    assert load_json(path) == {"a": 1.5, "b": [0, 1, 2], "c": None, "d": "completed", "e": [2, True],
                               "f": {"std": [["phi_b", 0.1]]}}
    assert os.listdir(tmp_path) == ["r.json"]
    with pytest.raises(ConfigError, match="no JSON form"):
        save_json({"x": object()}, tmp_path / "bad.json")
    assert os.listdir(tmp_path) == ["r.json"]


# --------------------------------------------------------------------------- plots
def test_plots_write_png_atomically(tmp_path):
    ds = _rich_dataset()
    out = plot_timeseries(ds, ["v_rx", "phi_b", "a_cmd", "a_x"], tmp_path / "ts.png", title="toy")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    model = double_integrator()
    xy = simulate(model, ConstantControl([0.1]), [0.0, 1.0], 1.0, 0.1)
    out2 = plot_xy(xy, tmp_path / "xy.pdf", reference=np.c_[np.linspace(0, 1, 5), np.zeros(5)], x="pos", y="vel")
    assert out2.read_bytes()[:4] == b"%PDF"
    assert sorted(os.listdir(tmp_path)) == ["ts.png", "xy.pdf"]
    with pytest.raises(ConfigError, match="unknown variables"):
        plot_timeseries(ds, ["nope"], tmp_path / "x.png")
    with pytest.raises(ConfigError, match="no position pair"):
        plot_xy(ds, tmp_path / "x.png")


def test_vector_and_matrix_outputs_match_per_sample_evaluation():
    """Outputs are evaluated once with output_function.map(N); check against one call per sample (exact)."""
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    M = ca.vertcat(ca.horzcat(x[0], 2 * x[1]), ca.horzcat(3 * x[0], 4 * u[0]))
    model = Model.from_casadi(
        "outs", x, u, ca.vertcat(x[1], -x[0] + u[0]), state_names=["q", "qdot"], control_names=["force"],
        outputs={"col": (ca.vertcat(x[0], x[1] * u[0]), "m"), "row": (ca.horzcat(x[1], 5 * x[0]), "m"), "mat": (M, "1")},
    )
    ds = simulate(model, FeedForward(lambda t: [math.sin(3 * t)]), [1.0, 0.0], 1.0, 0.05)
    assert ds.col.dims == ("time", "col_index") and ds.mat.dims == ("time", "mat_row", "mat_col")
    h = model.output_function
    for k in range(ds.sizes["time"]):
        ref = h(x=[ds.q.values[k], ds.qdot.values[k]], u=ds.force.values[k], p=[])
        np.testing.assert_array_equal(ds.col.values[k], np.array(ref["col"]).ravel())
        np.testing.assert_array_equal(ds.row.values[k], np.array(ref["row"]).ravel())
        np.testing.assert_array_equal(ds.mat.values[k], np.array(ref["mat"]))


def test_measurement_carries_previous_applied_control_and_outputs_before_update():
    """y.u_prev is the clipped control of the last step (u_init first); outputs are h(x_k, u_{k-1} + d_u)."""
    model = oscillator()
    rec = Recorder(u=5.0)
    ds = simulate(model, rec, [1.0, 0.0], 0.3, 0.1, actuator_limits={"force": (-1.0, 1.0)}, u_init=[0.25],
                  disturbance=Disturbance(control=lambda t, x: [0.5]))
    assert rec.seen[0].u_prev.tolist() == [0.25] and rec.seen[1].u_prev.tolist() == [1.0]
    assert rec.seen[0]["acc"] == pytest.approx(-1.0 + 0.25, abs=1e-15)  # u_init, no disturbance before t0
    x1 = rec.seen[1].x
    assert rec.seen[1]["acc"] == pytest.approx(-x1[0] + 1.0 + 0.5, abs=1e-15)
    assert np.asarray(rec.seen[1]).tolist() == x1.tolist() and set(rec.seen[1]) == {"q", "qdot", "energy", "acc"}
    np.testing.assert_allclose(ds.acc.values, -ds.q.values + ds.force.values + 0.5, rtol=0, atol=1e-15)
    with pytest.raises(ModelError, match="u_init has shape"):
        simulate(model, rec, [1.0, 0.0], 0.3, 0.1, u_init=[0.0, 1.0])
