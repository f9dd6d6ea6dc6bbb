"""A warm parametric re-solve of the lane change equals a fresh build and solve (issue 15).

The lane change maximizes the entry speed: its cost is ``-v_rx(0) / 10``.  With
the entry speed bounded by a parameter, ``v_rx(0) <= v_max``, an active bound
fixes the optimum in closed form: cost ``-v_max / 10``, entry speed ``v_max``
(any feasible trajectory entering at ``v_max`` is optimal, so only the cost and
the entry speed are unique, not the trajectory).  An inactive bound leaves the
unconstrained optimum.  Each warm re-solve (the built solver reused, started
from the unconstrained solution, primal and dual) is checked against that
closed form and against a new OCP built and solved from the guess.
"""

from __future__ import annotations

import math

import pytest

from singletrack.ocp.maneuvers import ManeuverOptions, build_lane_change
from singletrack.status import SolveStatus

# Ipopt stops at tol = 1e-8 and relaxes every bound by bound_relax_factor = 1e-8 relative, so the entry speed may
# sit ~1e-8 x 50 m/s = 5e-7 m/s past its bound and the cost differ by ~5e-8: 1e-6 relative is above those
# stopping effects by ~20x and far below any difference between two distinct optima.
REL = 1e-6


def lane_change(N):
    ocp, md, guess = build_lane_change(ManeuverOptions(N=N))
    ocp.parameter("v_entry_max")
    ocp.add_boundary_constraint(lambda x0, xT, T, p: x0["v_rx"] - p["v_entry_max"], -math.inf, 0.0,
                                name="entry_speed")
    return ocp, guess


@pytest.fixture(scope="module")
def first():
    ocp, guess = lane_change(20)
    ocp.set_value("v_entry_max", 100.0)
    res = ocp.solve("ipopt", initial_guess=guess, verify=False)
    assert res.status is SolveStatus.SOLVED, res.message
    return ocp, res


@pytest.mark.parametrize("fraction", [0.9, 1.05])
def test_warm_resolve_equals_fresh_solve(first, fraction):
    ocp, r0 = first
    v_star = float(r0.state("v_rx")[0])
    bound = fraction * v_star
    ocp.set_value("v_entry_max", bound)
    warm = ocp.solve("ipopt", initial_guess=r0, verify=False)
    fresh_ocp, guess = lane_change(20)
    fresh_ocp.set_value("v_entry_max", bound)
    fresh = fresh_ocp.solve("ipopt", initial_guess=guess, verify=False)
    assert warm.status is SolveStatus.SOLVED and fresh.status is SolveStatus.SOLVED, (warm.message, fresh.message)
    assert warm.stats["warm_start"] and not fresh.stats["warm_start"]
    assert warm.iterations < fresh.iterations
    assert warm.cost == pytest.approx(fresh.cost, rel=REL)
    v_warm = float(warm.state("v_rx")[0])
    if fraction < 1.0:  # active: the closed form
        assert v_warm == pytest.approx(bound, rel=REL)
        assert warm.cost == pytest.approx(-bound / 10.0, rel=REL)
    else:  # inactive: the unconstrained optimum
        assert v_warm < bound
        assert warm.cost == pytest.approx(r0.cost, rel=REL)
