"""Why a closed-loop run ends: `Termination`, its `SolveStatus`, and the stop conditions.

A run ends when it reaches ``t_final`` (`Termination.COMPLETED`), when a
``stop_when`` condition returns a reason (`Termination.STOP_WHEN`; `roll_limit`
is the usual one, a fall), or when a value it cannot continue from appears: a
non-finite state, control or disturbance, or an integrator error. `Outcome`
records which, when and where; the Dataset stores it as the attributes
``termination``, ``termination_time``, ``termination_detail`` and the common
result fields ``status``, ``success``, ``message`` of `singletrack.status`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from singletrack._validate import positive
from singletrack.models.core import Model
from singletrack.status import SolveStatus

__all__ = ["Termination", "SimulationWarning", "Outcome", "StopCondition", "roll_limit"]

_DEG = math.pi / 180.0

#: ``stop_when(t, x) -> reason``: ``t`` in s, ``x`` the true state, shape (n_x,); a truthy
#: return (a reason string, or True) ends the run.
StopCondition = Callable[[float, np.ndarray], "str | bool | None"]


class SimulationWarning(UserWarning):
    """A simulation stopped or produced non-finite values; the dataset attributes say where."""


class Termination(str, Enum):  # noqa: UP042 (StrEnum would change str() of the members)
    """Why a simulation ended (stored as ``ds.attrs["termination"]``)."""

    COMPLETED = "completed"
    STOP_WHEN = "stop_when"
    NAN_STATE = "nan_state"
    NAN_CONTROL = "nan_control"
    NAN_DISTURBANCE = "nan_disturbance"
    INTEGRATOR_ERROR = "integrator_error"

    @property
    def status(self) -> SolveStatus:
        """The common `SolveStatus`: completed -> SOLVED, stop_when -> STOPPED, nan_* -> NOT_FINITE,
        integrator_error -> SOLVER_ERROR."""
        return _STATUS[self]


_STATUS = {
    Termination.COMPLETED: SolveStatus.SOLVED,
    Termination.STOP_WHEN: SolveStatus.STOPPED,
    Termination.NAN_STATE: SolveStatus.NOT_FINITE,
    Termination.NAN_CONTROL: SolveStatus.NOT_FINITE,
    Termination.NAN_DISTURBANCE: SolveStatus.NOT_FINITE,
    Termination.INTEGRATOR_ERROR: SolveStatus.SOLVER_ERROR,
}


@dataclass(frozen=True)
class Outcome:
    """How a run ended.

    Attributes
    ----------
    termination : Termination
    time : float
        ``termination_time``, s: the end of the run, the time of the stop, or
        the end of the step that failed.
    detail : str
        The offending variable names (comma-separated), the ``stop_when``
        reason, or the integrator's last message line.
    message : str
        One sentence for people; a failure's message is also the
        `SimulationWarning` the run emits.
    """

    termination: Termination
    time: float
    detail: str = ""
    message: str = ""

    @property
    def status(self) -> SolveStatus:
        """`Termination.status`."""
        return self.termination.status

    @property
    def success(self) -> bool:
        """``status.success``: only a run that reached ``t_final``."""
        return self.status.success

    @property
    def warns(self) -> bool:
        """A failure (not a completed run, not a requested stop) is reported as a `SimulationWarning`."""
        return self.termination not in (Termination.COMPLETED, Termination.STOP_WHEN)

    @classmethod
    def completed(cls, t: float) -> Outcome:
        return cls(Termination.COMPLETED, t, "", f"ran to t = {t:g} s")

    @classmethod
    def nonfinite(cls, termination: Termination, t: float, values: np.ndarray, names: Sequence[str],
                  template: str) -> Outcome:
        """A non-finite value: ``template`` is formatted with ``detail`` (the offending names)."""
        detail = ",".join(nonfinite_names(values, names))
        return cls(termination, t, detail, template.format(detail=detail))


def check_stop(stop_when: StopCondition | None, t: float, x: np.ndarray) -> Outcome | None:
    """Ask ``stop_when`` about the true state ``x`` at ``t`` (s); None to go on."""
    if stop_when is None:
        return None
    reason = stop_when(t, x.copy())
    if not reason:
        return None
    detail = reason if isinstance(reason, str) else "stop_when returned True"
    return Outcome(Termination.STOP_WHEN, t, detail, f"stopped at t = {t:g} s: {detail}")


def finite(arr: np.ndarray) -> bool:
    """All entries finite, for a short 1-D vector."""
    # ~0.5 us for a short vector, vs ~3 us for np.all(np.isfinite(arr)): this runs every step.
    return all(map(math.isfinite, arr.tolist()))


def nonfinite_names(arr: np.ndarray, names: Sequence[str]) -> list[str]:
    """Names of the non-finite entries of ``arr``."""
    return [n for n, v in zip(names, arr) if not math.isfinite(v)]


def roll_limit(model: Model, degrees: float = 60.0, state: str = "phi_b") -> StopCondition:
    """A ``stop_when`` for `simulate` that ends the run when ``|state| > degrees`` (a fall).

    Parameters
    ----------
    model : Model
        Model whose state ``state`` (rad) is watched.
    degrees : float
        Limit, deg (> 0).
    state : str
        State name.

    Returns
    -------
    callable ``(t, x) -> str | None``
        The reason ``"fall: |phi_b| > 60 deg"`` once the limit is passed, else None.
    """
    degrees = positive("roll_limit: degrees", degrees, unit="deg")
    i, limit = model.x.index(state), degrees * _DEG
    reason = f"fall: |{state}| > {degrees:g} deg"
    return lambda t, x: reason if abs(x[i]) > limit else None
