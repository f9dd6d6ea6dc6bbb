"""The shared foundations: argument validation, the status vocabulary, rk4, ModelInfo, ActuatorLimits."""

import math

import casadi as ca
import numpy as np
import pytest

from singletrack._validate import finite, in_range, instance_of, integer, named_pairs, nonnegative, one_of, positive
from singletrack.errors import ConfigError, ModelError
from singletrack.models import ActuatorLimits, ModelInfo, motorcycle, rk4
from singletrack.models.ch2_motorcycle import MotorcycleInfo, motorcycle_actuator_limits, motorcycle_info
from singletrack.models.core import Model
from singletrack.status import SolveReport, SolveStatus

# ----------------------------------------------------------------------------- _validate


@pytest.mark.parametrize("call, text", [
    (lambda: positive("NMPCOptions.dt", 0.0, unit="s"), "NMPCOptions.dt = 0.0 s; accepted: finite > 0"),
    (lambda: positive("dt", math.inf), "dt = inf; accepted: finite > 0"),
    (lambda: positive("dt", "0.1"), "dt = '0.1'; accepted: finite > 0"),
    (lambda: positive("dt", True), "dt = True; accepted: finite > 0"),
    (lambda: nonnegative("k", -1), "k = -1; accepted: finite >= 0"),
    (lambda: finite("t0", math.nan), "t0 = nan; accepted: finite float"),
    (lambda: integer("horizon", 1, minimum=2), "horizon = 1; accepted: integer >= 2"),
    (lambda: integer("horizon", 3.0, minimum=2), "horizon = 3.0; accepted: integer >= 2"),
    (lambda: integer("degree", 10, minimum=1, maximum=9), "degree = 10; accepted: integer in [1, 9]"),
    (lambda: one_of("mode", "sqp", ("nlp", "rti")), "mode = 'sqp'; accepted: 'nlp', 'rti'"),
    (lambda: in_range("s_w_max", 1.0, 0.0, 1.0, closed=(False, False)), "s_w_max = 1.0; accepted: in (0, 1)"),
    (lambda: in_range("mu", math.nan, 0.0, 2.0), "mu = nan; accepted: in [0, 2]"),
    (lambda: named_pairs("std", {"phi_b": -1.0}, ("phi_b",)), "std['phi_b'] = -1.0; accepted: finite >= 0"),
    (lambda: named_pairs("std", {"psi": 1.0}, ("phi_b", "X")), "std: key 'psi'; accepted: X, phi_b"),
    (lambda: instance_of("ds", 3, (list, dict)), "ds of type int; accepted: list or dict"),
])
def test_validate_messages_name_the_argument_value_and_what_is_accepted(call, text):
    with pytest.raises(ConfigError) as info:
        call()
    assert str(info.value) == text


def test_validate_returns_canonical_values():
    assert positive("x", np.float32(0.5)) == 0.5 and isinstance(positive("x", 1), float)
    assert positive("x", math.inf, allow_inf=True) == math.inf
    assert integer("n", np.int64(7), minimum=0) == 7 and type(integer("n", np.int64(7))) is int
    assert named_pairs("std", {"b": 2, "a": 1.5}, ("a", "b")) == (("a", 1.5), ("b", 2.0))
    assert named_pairs("std", None, ()) == ()
    assert in_range("x", 0.0, 0.0, 1.0) == 0.0


# ----------------------------------------------------------------------------- status


def test_solve_status_success_words():
    ok = {s for s in SolveStatus if s.success}
    assert ok == {SolveStatus.SOLVED, SolveStatus.ACCEPTABLE, SolveStatus.OPTIMAL, SolveStatus.FULL_SLIP}
    assert len({s.value for s in SolveStatus}) == len(SolveStatus)  # no aliases: one word, one meaning


def test_solve_report_protocol_is_structural():
    class R:
        status = SolveStatus.SOLVED
        message = ""
        solve_time_s = 0.0
        success = True

    assert isinstance(R(), SolveReport)


# ----------------------------------------------------------------------------- rk4


def test_rk4_on_a_linear_ode_is_the_fourth_order_taylor_polynomial():
    # For xdot = a x one RK4 step multiplies x by sum_{k<=4} (a h)^k / k! exactly (RK4's stability function).
    a, h = -1.7, 0.3
    z = a * h
    expected = sum(z**k / math.factorial(k) for k in range(5))
    assert rk4(lambda x: a * x, 1.0, h) == pytest.approx(expected, rel=1e-15)  # rounding only
    # substeps: the product of the per-step factors
    assert rk4(lambda x: a * x, 1.0, h, substeps=3) == pytest.approx(
        sum((z / 3) ** k / math.factorial(k) for k in range(5)) ** 3, rel=1e-14)


def test_rk4_converges_with_order_four_and_works_on_casadi():
    # A nonlinear problem with a closed form: xdot = -x^2, x(0) = 1 -> x(t) = 1 / (1 + t).
    errs = [abs(rk4(lambda x: -x * x, 1.0, 1.0, substeps=n) - 0.5) for n in (8, 16)]
    assert math.log2(errs[0] / errs[1]) == pytest.approx(4.0, abs=0.15)  # asymptotic order 4
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [rk4(lambda z: -z * z, x, 1.0, substeps=8)])
    assert float(f(1.0)) == pytest.approx(rk4(lambda z: -z * z, 1.0, 1.0, substeps=8), rel=1e-15)


# ----------------------------------------------------------------------------- ModelInfo


def test_model_info_is_typed_and_found_through_derived_models():
    m = motorcycle(tire="smooth")
    assert isinstance(m.info, MotorcycleInfo) and m.info.options.tire == "smooth"
    derived = ModelInfo(params=m.info.params, base=ModelInfo(base=m.info))
    assert derived.find(MotorcycleInfo) is m.info
    x, u = ca.SX.sym("x"), ca.SX.sym("u")
    plain = Model.from_casadi("plain", x, u, -x + u, state_names=["q"], control_names=["f"])
    assert plain.info.find(MotorcycleInfo) is None
    with pytest.raises(ConfigError, match="is not a motorcycle"):
        motorcycle_info(plain, "NMPCTracking")
    with pytest.raises(ModelError, match="info of type dict"):
        Model.from_casadi("bad", x, u, -x, state_names=["q"], control_names=["f"], info={"params": 1})


# ----------------------------------------------------------------------------- ActuatorLimits


def test_actuator_limits_follow_the_names_not_an_order():
    lim = motorcycle_actuator_limits(omega_sigma_max=2.0, lambda_front_max=0.08)
    order = ("lambda_rs", "omega_sigma", "lambda_fs")
    assert lim.lower(order).tolist() == [-0.1, -2.0, 0.0]
    assert lim.upper(order).tolist() == [0.1, 2.0, 0.08]
    u, clipped = lim.clip(order, [0.5, -3.0, 0.05])
    assert u.tolist() == [0.1, -2.0, 0.05] and clipped.tolist() == [True, True, False]
    assert lim.scale("lambda_fs") == 0.08 and lim.scale("omega_sigma") == 2.0
    partial = ActuatorLimits({"omega_sigma": (-1.0, 1.0)})
    assert partial.upper(order).tolist() == [math.inf, 1.0, math.inf]  # unnamed controls are free
    assert lim.replace(lambda_fs=(0.0, 0.2))["lambda_fs"] == (0.0, 0.2)
    assert ActuatorLimits(lim.as_dict()) == lim and hash(ActuatorLimits(lim.as_dict())) == hash(lim)


def test_actuator_limits_refuse_bad_input():
    with pytest.raises(ConfigError, match=r"actuator_limits\['force'\] = \(1, -1\); accepted: lo <= hi"):
        ActuatorLimits({"force": (1, -1)})
    with pytest.raises(ConfigError, match="accepted: \\(lo, hi\\) floats"):
        ActuatorLimits({"force": 3.0})
    with pytest.raises(ConfigError, match=r"unknown control\(s\) \['thrust'\]"):
        ActuatorLimits({"thrust": (-1, 1)}).lower(("force",))
    with pytest.raises(ConfigError, match="omega_sigma_max = -1.0 1/s"):
        motorcycle_actuator_limits(omega_sigma_max=-1.0)
