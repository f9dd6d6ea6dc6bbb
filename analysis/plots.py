"""Figures of simulation datasets: stacked time series and the ground-plane trajectory.

Figures are drawn on a bare `matplotlib.figure.Figure` with the Agg canvas:
no pyplot, no global backend switch, no figure registry to leak. Files are
written atomically (rendered to a temp file in the destination's directory,
then renamed). Angles stay in radians in the data; only the figure shows
degrees.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from singletrack.analysis.io import atomic_path
from singletrack.errors import ConfigError

__all__ = ["plot_timeseries", "plot_xy", "save_figure"]

_RAD_TO_DEG = 180.0 / math.pi
# Candidate (x, y) state names of the ground-plane position, in order of preference.
_XY_CANDIDATES = (("X", "Y"), ("x", "y"), ("x_r", "y_r"), ("x_b", "y_b"), ("X_r", "Y_r"), ("p_x", "p_y"))


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 150) -> Path:
    """Render ``fig`` to ``path`` atomically; the format follows the suffix (png, pdf, svg...)."""
    dest = Path(path)
    fmt = dest.suffix.lstrip(".").lower()
    if not fmt:
        raise ConfigError(f"path = {str(path)!r} has no suffix; accepted: a file name ending in .png, .pdf, .svg...")
    FigureCanvasAgg(fig)
    supported = fig.canvas.get_supported_filetypes()
    if fmt not in supported:
        raise ConfigError(f"path suffix {fmt!r} is not a figure format; accepted: {sorted(supported)}")
    with atomic_path(dest) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)
    return dest


def _to_degrees(unit: str) -> tuple[float, str] | None:
    u = unit.replace(" ", "")
    if u == "rad":
        return _RAD_TO_DEG, "deg"
    if u.startswith("rad/"):
        return _RAD_TO_DEG, "deg/" + u[len("rad/"):]
    return None


def _wants_degrees(name: str, unit: str, units_in_degrees) -> bool:
    base = name[len("meas_"):] if name.startswith("meas_") else name
    if units_in_degrees == "auto":
        return _to_degrees(unit) is not None
    return base in units_in_degrees and _to_degrees(unit) is not None


def plot_timeseries(
    ds: xr.Dataset,
    variables: Sequence[str],
    path: str | os.PathLike,
    units_in_degrees: Iterable[str] | Literal["auto"] = "auto",
    title: str | None = None,
    show_measured: bool = True,
) -> Path:
    """Stack one panel per variable against time and save the figure.

    Parameters
    ----------
    ds : xarray.Dataset
        A `singletrack.mpc.simulation.simulate` result (or any dataset whose
        variables are 1-D over ``time`` or ``control_time`` with a ``units``
        attribute).
    variables : sequence of str
        Panel order, top to bottom.
    path : str or PathLike
        Output file; its suffix sets the format.
    units_in_degrees : iterable of str or "auto"
        Variables shown in degrees (rad -> deg, rad/s -> deg/s); ``"auto"``
        converts every variable whose unit is rad or rad/... The dataset is
        not modified.
    title : str, optional
        Figure title.
    show_measured : bool
        Overlay ``meas_<name>`` (the noisy signal the controller saw) as dots
        when the dataset has it.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    if not isinstance(ds, xr.Dataset):
        raise ConfigError(f"plot_timeseries: ds of type {type(ds).__name__}; accepted: xarray.Dataset")
    variables = list(variables)
    if not variables:
        raise ConfigError("plot_timeseries: variables is empty; accepted: at least one variable name")
    missing = [v for v in variables if v not in ds.variables]
    if missing:
        raise ConfigError(f"plot_timeseries: unknown variables {missing}; known: {sorted(map(str, ds.data_vars))}")
    if units_in_degrees != "auto":
        units_in_degrees = set(units_in_degrees)
    fig = Figure(figsize=(7.0, 1.9 * len(variables) + 0.6), layout="constrained")
    axes = fig.subplots(len(variables), 1, sharex=True, squeeze=False)[:, 0]
    for ax, name in zip(axes, variables):
        da = ds[name]
        if da.ndim != 1:
            raise ConfigError(f"plot_timeseries: {name!r} has dims {da.dims}; accepted: one time dimension")
        unit = str(da.attrs.get("units", ""))
        scale, shown_unit = 1.0, unit
        if _wants_degrees(name, unit, units_in_degrees):
            scale, shown_unit = _to_degrees(unit)
        t = np.asarray(da[da.dims[0]].values, dtype=float)
        vals = np.asarray(da.values, dtype=float)
        drawstyle = "steps-post" if da.attrs.get("kind") in ("control", "command") else "default"
        ax.plot(t, vals * scale, lw=1.2, drawstyle=drawstyle, label=name)
        meas = f"meas_{name}"
        if show_measured and meas in ds.data_vars:
            mda = ds[meas]
            ax.plot(np.asarray(mda[mda.dims[0]].values, dtype=float), np.asarray(mda.values, dtype=float) * scale,
                    ".", ms=2.0, alpha=0.5, label="measured")
            ax.legend(loc="best", fontsize="small")
        ax.set_ylabel(f"{name} [{shown_unit}]" if shown_unit else name)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def _reference_xy(reference) -> np.ndarray:
    """(M, 2) points of a reference: an array, or a path object with ``position(s)`` and ``length``."""
    if hasattr(reference, "position"):
        length = getattr(reference, "length", None)
        length = length() if callable(length) else length
        if length is None:
            raise ConfigError("plot_xy: a path reference needs a 'length' (arc length, m)")
        s = np.linspace(0.0, float(length), 400)
        pts = np.asarray(reference.position(s), dtype=float)
        if pts.shape == (2, s.size):
            pts = pts.T
    else:
        pts = np.asarray(reference, dtype=float)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise ConfigError(f"plot_xy: reference has shape {pts.shape}; accepted: (M, 2) points or a path object")
    return pts[:, :2]


def plot_xy(
    ds: xr.Dataset,
    path: str | os.PathLike,
    reference=None,
    x: str | None = None,
    y: str | None = None,
    title: str | None = None,
    y_down: bool = False,
) -> Path:
    """Plot the ground-plane trajectory (equal axes) and optionally a reference.

    Parameters
    ----------
    ds : xarray.Dataset
        Simulation result with position states over ``time``.
    path : str or PathLike
        Output file; its suffix sets the format.
    reference : array_like of shape (M, 2), or path object, optional
        Desired trajectory in m; a path object provides ``position(s)``
        (returning (M, 2) or (2, M)) and ``length``.
    x, y : str, optional
        Names of the position variables (m). By default the first present
        pair of ``X/Y``, ``x/y``, ``x_r/y_r``, ``x_b/y_b``, ``X_r/Y_r``, ``p_x/p_y``.
    title : str, optional
    y_down : bool
        Draw the y axis pointing down the page: with SAE axes (z down) this is
        the view from above, so a right turn (positive yaw) looks like one.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    if not isinstance(ds, xr.Dataset):
        raise ConfigError(f"plot_xy: ds of type {type(ds).__name__}; accepted: xarray.Dataset")
    if (x is None) != (y is None):
        raise ConfigError("plot_xy: give both x and y variable names, or neither")
    if x is None:
        for cx, cy in _XY_CANDIDATES:
            if cx in ds.data_vars and cy in ds.data_vars:
                x, y = cx, cy
                break
        else:
            raise ConfigError(
                f"plot_xy: no position pair among {list(_XY_CANDIDATES)} in the dataset; pass x= and y="
            )
    for name in (x, y):
        if name not in ds.data_vars:
            raise ConfigError(f"plot_xy: unknown variable {name!r}; known: {sorted(map(str, ds.data_vars))}")
    fig = Figure(figsize=(6.0, 6.0), layout="constrained")
    ax = fig.subplots()
    if reference is not None:
        ref = _reference_xy(reference)
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.0, label="reference")
    xs, ys = np.asarray(ds[x].values, dtype=float), np.asarray(ds[y].values, dtype=float)
    ax.plot(xs, ys, lw=1.5, label="trajectory")
    ax.plot(xs[:1], ys[:1], "o", ms=5, label="start")
    ax.set_xlabel(f"{x} [{ds[x].attrs.get('units', 'm')}]")
    ax.set_ylabel(f"{y} [{ds[y].attrs.get('units', 'm')}]")
    ax.set_aspect("equal", adjustable="datalim")
    if y_down:
        ax.invert_yaxis()
        ax.set_ylabel(ax.get_ylabel() + "  (SAE: view from above)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)
