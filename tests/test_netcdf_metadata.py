"""NetCDF metadata (issue 18): units and a readable long_name on every variable; Conventions, history,
version and command line on every file."""

from __future__ import annotations

import sys

import casadi as ca
import numpy as np
import pytest
import xarray as xr

from singletrack import __version__
from singletrack.analysis.io import load_dataset, save_dataset
from singletrack.models.core import Model
from singletrack.mpc.simulation import Disturbance, simulate
from singletrack.ocp.result import OCPResult
from singletrack.status import SolveStatus


def _toy() -> Model:
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    return Model.from_casadi("toy", x, u, ca.vertcat(x[1], -x[0] + u[0]), state_names=["q", "qdot"],
                             control_names=["force"], state_units=["m", "m/s"], control_units=["N"],
                             outputs={"energy": (0.5 * (x[0] ** 2 + x[1] ** 2), "J")})


class _Info:
    info_units = {"cost": "J"}

    def reset(self, t0, x0):
        self.n = 0

    def step(self, t, y):
        self.n += 1
        return np.array([-2.0 * np.asarray(y)[1]]), {"status": "ok", "iterations": self.n, "converged": True,
                                                     "solve_time": 1e-3, "cost": 0.5, "residual": 1e-9}


def _check_every_variable(ds: xr.Dataset):
    for name in ds.variables:
        attrs = ds[name].attrs
        assert isinstance(attrs.get("units"), str) and attrs["units"], f"{name}: no units"
        long = attrs.get("long_name", "")
        assert isinstance(long, str) and long and long != name, f"{name}: long_name {long!r} is not readable"


def _check_provenance(ds: xr.Dataset):
    assert ds.attrs["Conventions"] == "CF-1.10"
    assert ds.attrs["singletrack_version"] == __version__
    assert ds.attrs["command_line"].split()[0].endswith(sys.argv[0].split("/")[-1])
    assert ds.attrs["command_line"] in ds.attrs["history"]
    assert ds.attrs["history"][:4].isdigit() and "Z: " in ds.attrs["history"]  # "<ISO UTC time>: <command>"


def test_simulation_file_has_units_long_names_and_provenance(tmp_path):
    ds = simulate(_toy(), _Info(), [1.0, 0.0], 0.2, 0.01, control_period=0.02,
                  actuator_limits={"force": (-0.5, 0.5)},
                  disturbance=Disturbance(control=lambda t, x: np.array([0.01]), state=lambda t, x: np.zeros(2)))
    save_dataset(ds, tmp_path / "sim.nc")
    back = load_dataset(tmp_path / "sim.nc")
    xr.testing.assert_identical(back, ds)  # stamped when built: the writer adds nothing
    _check_every_variable(back)
    _check_provenance(back)
    assert back["info_cost"].attrs["units"] == "J"  # declared by the controller
    assert back["info_solve_time"].attrs["units"] == "s"
    assert back["info_iterations"].attrs["units"] == "1" and back["clipped_force"].attrs["units"] == "1"
    assert back["info_residual"].attrs["units"] == "unknown"  # not declared: said so, not invented


def test_ocp_dataset_has_units_long_names_and_provenance(tmp_path):
    m = _toy()
    t = np.linspace(0.0, 1.0, 5)
    res = OCPResult(SolveStatus.OPTIMAL, "ok", "ipopt", "multiple_shooting", t, np.ones((5, 2)), np.zeros((4, 1)),
                    1.0, 0.0, 3, 0.1, 0.0, m.state_names, m.control_names, m.p_default)
    ds = res.to_dataset(m)
    save_dataset(ds, tmp_path / "solution.nc")
    back = load_dataset(tmp_path / "solution.nc")
    _check_every_variable(back)
    _check_provenance(back)
    assert back["time"].attrs["units"] == "s" and back["q"].attrs["units"] == "m"
    assert back["energy"].attrs["units"] == "J"


def test_writer_stamps_a_dataset_without_provenance(tmp_path):
    ds = xr.Dataset({"v": ("s", np.arange(3.0), {"units": "m/s", "long_name": "speed"})},
                    coords={"s": ("s", np.arange(3.0), {"units": "m", "long_name": "arc length"})})
    save_dataset(ds, tmp_path / "p.nc")
    _check_provenance(load_dataset(tmp_path / "p.nc"))
    assert "Conventions" not in ds.attrs  # the caller's dataset is not modified


@pytest.mark.parametrize("attr", ["Conventions", "history"])
def test_writer_keeps_existing_provenance(tmp_path, attr):
    ds = xr.Dataset(attrs={attr: "given"})
    save_dataset(ds, tmp_path / "p.nc")
    assert load_dataset(tmp_path / "p.nc").attrs[attr] == "given"
