"""The printed start of the eight-path scenario, completed: launch OCP + lap-tracking NMPC (issue 19, part 3).

`launch_reference` solves the launch OCP (`singletrack.ocp.maneuvers.launch`) from (0, 40) at
0.1 m/s upright onto the minimum-time lap of (2.66) at ``tau_join`` (default 10: the crossing of the
"8", where the lap rolls through upright) and returns a `LaunchLapReference` (launch, then the flying
lap).  The OCP is solved first with the speed-only join (``tau``, ``v_rx``, the offset), whose
solution starts the full-state join: from the default guess the full-state join stops at a point of
local infeasibility (measured: 2.3e-4 at ``tau_join`` = 5, docs/reproduction.md).
`run_launch` runs `LapTrackingNMPC` on it under `run_lap_tracking`'s settings (exact-tire plant,
§2.6.3 noise, the comparison's state filter); `launch_metrics` adds the authority crossing and the
fall/lift checks to `lap_metrics`; `plot_launch` draws speed, roll, steer and the sign of the
steering's roll authority against time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from singletrack.analysis.lap_tracking import LapRun, optimal_lap, run_lap_tracking
from singletrack.mpc.launch import LaunchLapReference, lap_time_at_tau, stable_rk4_substeps
from singletrack.mpc.nmpc.options import NMPCOptions
from singletrack.ocp.maneuvers.launch import LaunchOptions, authority_crossing_speed, build_launch, steering_authority
from singletrack.ocp.maneuvers.models import lap_motorcycle
from singletrack.ocp.maneuvers.options import ManeuverOptions

__all__ = ["launch_reference", "run_launch", "launch_metrics", "plot_launch", "launch_nmpc_options", "TAU_JOIN"]

#: The join: the crossing of the "8" (2.66) at tau = 10, where the lap passes upright (roll 0.10 rad).
TAU_JOIN = 10.0


def launch_reference(lap=None, tau_join: float = TAU_JOIN, options: LaunchOptions | None = None,
                     cache: Path | None = None) -> LaunchLapReference:
    """The launch OCP onto ``lap`` (default: `optimal_lap("eight-laptime")`, N = 40) as a `LaunchLapReference`.

    ``cache``: an ``.npz`` read if present, else written (its name should say the options).
    Raises RuntimeError if the OCP fails.
    """
    from singletrack.ocp.ocp import InitialGuess

    lap = lap or optimal_lap("eight-laptime")
    model = lap_motorcycle(ManeuverOptions())
    t_join = lap_time_at_tau(lap, tau_join)
    if cache is not None and Path(cache).exists():
        d = np.load(cache)
        return LaunchLapReference(d["t"], d["x"], d["u"], list(d["state_names"]), list(d["control_names"]),
                                  lap, float(d["t_join"]), model)
    o = options or LaunchOptions()
    x_join = dict(zip(lap.state_names, lap.states(t_join)[0]))
    stats = {}
    res = None
    for join in ("speed", "state"):
        ocp, md, guess = build_launch(x_join, o, join=join)
        start = guess if res is None else InitialGuess(res.t, res.x, res.u, res.t_final)
        res = ocp.solve("ipopt", options={"max_iter": o.max_iter}, initial_guess=start)
        stats[join] = {"status": res.status.value, "T_s": res.t_final, "iterations": res.iterations}
        if not res.success:
            raise RuntimeError(f"launch_reference: the {join} join at tau = {tau_join}: {res.status.value}: "
                               f"{res.message}")
    if cache is not None:
        Path(cache).parent.mkdir(parents=True, exist_ok=True)
        np.savez(cache, t=res.t, x=res.x, u=res.u, state_names=res.state_names, control_names=res.control_names,
                 t_join=t_join, t_final=res.t_final)
    ref = LaunchLapReference(res.t, res.x, res.u, res.state_names, res.control_names, lap, t_join, model)
    ref.solve_stats = stats
    return ref


def launch_nmpc_options(reference, dt: float = 0.05) -> NMPCOptions:
    """``reference`` (an `OCPLapReference` that starts slow, e.g. a `LaunchLapReference`): the comparison's
    NMPC grid (horizon 40, dt 0.05 s, RTI) with the RK4 substeps that keep the
    prediction stable at the launch's start (`stable_rk4_substeps` at the reference's first state
    and input: 21 at 0.1 m/s, against the default 4 that diverge below ~2 m/s; `singletrack.mpc.launch`)."""
    model = lap_motorcycle(ManeuverOptions())
    x0 = reference.states(0.0)[0, [reference.state_names.index(n) for n in model.state_names]]
    u0 = reference.controls(0.0)[0, [reference.control_names.index(n) for n in model.control_names]]
    return NMPCOptions(dt=dt, substeps=stable_rk4_substeps(model, x0, u0, dt))


def run_launch(reference: LaunchLapReference, *, t_final: float | None = None, seed: int = 0, noise: bool = True,
               actuator_limits=None, options: NMPCOptions | None = None, **kwargs) -> LapRun:
    """`run_lap_tracking` from the launch's start (0.1 m/s) on (2.66); default one standing lap x 1.1.

    ``options`` default `launch_nmpc_options` (the substeps of a stable prediction at walking pace).
    """
    T = 1.1 * reference.period if t_final is None else float(t_final)
    options = options or launch_nmpc_options(reference)
    run = run_lap_tracking(reference, noise=noise, t_final=T, seed=seed, actuator_limits=actuator_limits,
                           curve="eight-laptime", options=options, **kwargs)
    run.metrics["nmpc_substeps"] = options.substeps
    run.metrics.update(launch_metrics(run.dataset, reference, T))
    return run


def launch_metrics(ds, reference: LaunchLapReference, t_final: float) -> dict:
    """The launch's own numbers: when the speed passes the authority crossing, the launch time, and
    ``fell`` (the run stopped by the comparison's roll limit before ``t_final``, s)."""
    params = lap_motorcycle(ManeuverOptions()).info.params
    t = ds["time"].values
    v = ds["v_rx"].values
    vc = authority_crossing_speed(params)
    i = np.flatnonzero(v >= vc)
    return {"authority_crossing_speed_m_s": vc, "crossing_time_s": float(t[i[0]]) if i.size else None,
            "launch_ocp_time_s": reference.launch_time, "standing_lap_ocp_s": reference.period,
            "flying_lap_ocp_s": reference.lap.period, "speed_at_end_m_s": float(v[-1]),
            "max_roll_deg_first_2s": float(np.degrees(np.max(np.abs(ds["phi_b"].values[t <= 2.0])))),
            "fell": bool(t[-1] < float(t_final) - 0.01), **_lift_after_start(ds)}


def _lift_after_start(ds, t_start: float = 0.5) -> dict:
    """The first wheel lift (a normal load < 0) after ``t_start`` (s): time, which wheel, where (X, Y), speed."""
    t = ds["time"].values
    low = np.minimum(ds["F_fz"].values, ds["F_rz"].values)
    i = np.flatnonzero((t > t_start) & (low < 0))
    if not i.size:
        return {"lift_after_start_time_s": None}
    k = int(i[0])
    return {"lift_after_start_time_s": float(t[k]),
            "lift_after_start_wheel": "front" if ds["F_fz"].values[k] < 0 else "rear",
            "lift_after_start_XY_m": [float(ds["X"].values[k]), float(ds["Y"].values[k])],
            "lift_after_start_speed_m_s": float(ds["v_rx"].values[k]),
            "end_XY_m": [float(ds["X"].values[-1]), float(ds["Y"].values[-1])]}


def plot_launch(run: LapRun, path: Path | str, t_max: float | None = None) -> Path:
    """Speed, roll, steer (closed loop and the OCP's) and the sign of the steering authority against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from singletrack.analysis.plots import save_figure

    ds, ref = run.dataset, run.reference
    t = ds["time"].values
    T = t[-1] if t_max is None else min(float(t_max), t[-1])
    k = t <= T
    tr = np.linspace(0.0, T, 400)
    xr = ref.states(tr)
    params = lap_motorcycle(ManeuverOptions()).info.params
    auth = np.sign(steering_authority(params, ds["v_rx"].values[k]))
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    rows = (("v_rx", "v_rx, m/s", 1.0), ("phi_b", "roll phi_b, deg", 180 / np.pi), ("sigma", "steer sigma", 1.0))
    for a, (n, lab, f) in zip(ax, rows):
        a.plot(tr, f * xr[:, ref.state_names.index(n)], "k--", lw=1, label="launch OCP, then the lap")
        a.plot(t[k], f * ds[n].values[k], "C0", lw=1.2, label="NMPC, exact tyre, noise")
        a.set_ylabel(lab)
    ax[0].axhline(authority_crossing_speed(params), color="C3", lw=0.8, ls=":", label="1.3 m/s: authority = 0")
    ax[0].axvline(ref.launch_time, color="0.5", lw=0.8)
    ax[0].legend(fontsize=8)
    ax[3].step(t[k], auth, "C3", where="post")
    ax[3].set(ylabel="sign of g l_t l_b c_xi/l - h_b v^2/l", xlabel="time, s", yticks=[-1, 0, 1])
    fig.suptitle("eight-path launch from (0, 40) at 0.1 m/s (2.66)")
    fig.tight_layout()
    path = Path(path)
    save_figure(fig, path, dpi=120)  # atomic: a kill leaves no partial PNG (issue 18)
    plt.close(fig)
    return path
