"""Long meshes: Ipopt's MUMPS runs without MC64 scaling from `LONG_MESH_INTERVALS` intervals.

Why (measured, docs/reproduction.md "OCP at scale, sixth session"): MC64's scaling
duals grow linearly along the mesh chain and leave the double range near N = 240
on the lap OCPs.  Outside truth here: the bang-bang minimum time of the double
integrator, T = 2 sqrt(d) for |a| <= 1, reached on a long mesh with the switched
option; and the option's rules (caller's choice wins, other linear solvers untouched).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
from test_ocp import min_time_di

from singletrack.ocp.nlp_solve import LONG_MESH_INTERVALS, _solver_options
from singletrack.ocp.transcription import TranscriptionOptions
from singletrack.status import SolveStatus


def _ipopt(N: int, options: dict) -> dict:
    return _solver_options(SimpleNamespace(N=N), {}, "ipopt", options, False, False, False)["ipopt"]


def test_scaling_off_from_the_long_mesh_threshold_only():
    assert "mumps_scaling" not in _ipopt(LONG_MESH_INTERVALS - 1, {})
    assert _ipopt(LONG_MESH_INTERVALS, {})["mumps_scaling"] == 0


def test_the_callers_choice_wins():
    assert _ipopt(1000, {"mumps_scaling": 77})["mumps_scaling"] == 77
    assert "mumps_scaling" not in _ipopt(1000, {"linear_solver": "ma27"})


def test_long_mesh_reaches_the_closed_form():
    d, N = 1.7, LONG_MESH_INTERVALS + 10
    res = min_time_di(d, N, TranscriptionOptions()).solve("ipopt", {"tol": 1e-10})
    assert res.status is SolveStatus.SOLVED, res.message
    # N even puts the bang-bang switch (t = T/2) on a node, so the mesh optimum is the continuous one;
    # 1e-6 relative leaves room for Ipopt's tol = 1e-10 on the scaled KKT residual, nothing else
    assert res.t_final == pytest.approx(2.0 * math.sqrt(d), rel=1e-6)
