"""The `road` tire set of the TOPP limits (issue 18): peak 1.2 on dry asphalt (TRL PPR496) beside Table 2.1's."""

from __future__ import annotations

import pytest

from singletrack.analysis.topp_report import named_path
from singletrack.errors import ConfigError
from singletrack.models.params import load_params
from singletrack.ocp.topp import TIRE_SETS, TOPPProblem, motorcycle_limits, road_tire_peaks, solve_topp


def test_road_peaks_are_in_the_road_range_and_sourced():
    mx, my = road_tire_peaks()
    assert 1.1 <= mx <= 1.3 and 1.1 <= my <= 1.3
    from singletrack.ocp.topp.constraints import ROAD_TIRE_FILE

    assert "PPR496" in ROAD_TIRE_FILE.read_text()


def test_road_limits_follow_the_module_steps():
    p = load_params("motorcycle")
    lim = motorcycle_limits(rho=1.0, tire_set="road")
    mu = 1.2
    assert lim.tire_set == "road" and (lim.mu_x, lim.mu_y) == (mu, mu)
    assert lim.a_x_braking == pytest.approx(mu * p.g, rel=1e-15)  # step 3: mu_x m g over both wheels
    assert lim.a_y_max == pytest.approx(mu * p.g, rel=1e-15)
    # step 4 (Remark 2.3): l > mu_x h_b for the road tyre, so rear-only traction limits a
    assert p.l > mu * p.h_b
    assert lim.a_x_traction == pytest.approx(mu * p.g * (p.l - p.l_b) / (p.l - mu * p.h_b), rel=1e-15)
    assert motorcycle_limits(rho=1.0).tire_set == "table-2-1"


def test_unknown_tire_set_is_refused():
    with pytest.raises(ConfigError, match=r"tire_set = 'slick'; accepted: .*'table-2-1', 'road'"):
        motorcycle_limits(rho=1.0, tire_set="slick")
    assert TIRE_SETS == ("table-2-1", "road")


def test_road_lap_is_slower_than_table_2_1():
    path = named_path("eight")
    laps = {}
    for ts in TIRE_SETS:
        prof = solve_topp(TOPPProblem(path, 300, motorcycle_limits(rho=1.0, tire_set=ts).constraints))
        assert prof.success
        laps[ts] = prof.lap_time
    assert laps["road"] > laps["table-2-1"]  # less friction can only lengthen the optimal lap
