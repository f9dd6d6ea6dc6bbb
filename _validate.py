"""Argument validation with one message format: ``name = value; accepted: ...``.

Every check raises `singletrack.errors.ConfigError` naming the argument, its
value and what is accepted, and returns the validated value converted to its
canonical type, so a caller writes ``self.dt = positive("NMPCOptions.dt", dt, unit="s")``.
Validation never uses ``assert``.

Examples
--------
>>> positive("dt", 0.05, unit="s")
0.05
>>> integer("horizon", 40, minimum=2)
40
>>> one_of("mode", "rti", ("nlp", "rti"))
'rti'
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Collection, Mapping

from singletrack.errors import ConfigError

__all__ = ["positive", "nonnegative", "finite", "integer", "one_of", "in_range", "named_pairs", "instance_of"]


def _label(name: str, value: object, unit: str) -> str:
    return f"{name} = {value!r}" + (f" {unit}" if unit else "")


def _real(name: str, value: object, unit: str, accepted: str) -> float:
    if isinstance(value, (bool, str, bytes)):
        raise ConfigError(f"{_label(name, value, unit)}; accepted: {accepted}")
    try:
        return float(value)  # int, float, numpy scalars and 0-d arrays
    except (TypeError, ValueError):
        raise ConfigError(f"{_label(name, value, unit)}; accepted: {accepted}") from None


def positive(name: str, value: object, *, unit: str = "", allow_inf: bool = False) -> float:
    """``value > 0`` and finite (or ``+inf`` with ``allow_inf``); returns it as float."""
    accepted = "> 0 (inf allowed)" if allow_inf else "finite > 0"
    v = _real(name, value, unit, accepted)
    if not (v > 0 and (allow_inf or math.isfinite(v))):
        raise ConfigError(f"{_label(name, value, unit)}; accepted: {accepted}")
    return v


def nonnegative(name: str, value: object, *, unit: str = "", allow_inf: bool = False) -> float:
    """``value >= 0`` and finite (or ``+inf`` with ``allow_inf``); returns it as float."""
    accepted = ">= 0 (inf allowed)" if allow_inf else "finite >= 0"
    v = _real(name, value, unit, accepted)
    if not (v >= 0 and (allow_inf or math.isfinite(v))):
        raise ConfigError(f"{_label(name, value, unit)}; accepted: {accepted}")
    return v


def finite(name: str, value: object, *, unit: str = "") -> float:
    """A finite real number; returns it as float."""
    v = _real(name, value, unit, "finite float")
    if not math.isfinite(v):
        raise ConfigError(f"{_label(name, value, unit)}; accepted: finite float")
    return v


def integer(name: str, value: object, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer (not a bool, not a float) within ``[minimum, maximum]``; returns it as int."""
    if not isinstance(value, bool) and isinstance(value, numbers.Integral):
        v = int(value)
        if (minimum is None or v >= minimum) and (maximum is None or v <= maximum):
            return v
    # the message is built only on failure: this check sits on hot paths (path evaluation)
    if minimum is not None and maximum is not None:
        accepted = f"integer in [{minimum}, {maximum}]"
    elif minimum is not None:
        accepted = f"integer >= {minimum}"
    elif maximum is not None:
        accepted = f"integer <= {maximum}"
    else:
        accepted = "integer"
    raise ConfigError(f"{name} = {value!r}; accepted: {accepted}")


def one_of(name: str, value: object, accepted: Collection) -> object:
    """``value`` is one of ``accepted``; returns it unchanged."""
    try:
        ok = value in accepted
    except TypeError:  # unhashable value tested against a set
        ok = False
    if not ok:
        listed = ", ".join(repr(a) for a in accepted)
        raise ConfigError(f"{name} = {value!r}; accepted: {listed}")
    return value


def in_range(name: str, value: object, lower: float, upper: float, *, unit: str = "",
             closed: tuple[bool, bool] = (True, True)) -> float:
    """``lower <= value <= upper`` (each end open when ``closed`` says so); returns it as float."""
    lo_b, hi_b = ("[" if closed[0] else "("), ("]" if closed[1] else ")")
    accepted = f"in {lo_b}{lower:g}, {upper:g}{hi_b}" + (f" {unit}" if unit else "")
    v = _real(name, value, unit, accepted)
    lo_ok = v >= lower if closed[0] else v > lower
    hi_ok = v <= upper if closed[1] else v < upper
    if not (lo_ok and hi_ok):  # also False for NaN
        raise ConfigError(f"{_label(name, value, unit)}; accepted: {accepted}")
    return v


def named_pairs(name: str, value: Mapping | None, known: Collection[str], *,
                accepted_value: str = "finite >= 0", check=None) -> tuple[tuple[str, float], ...]:
    """A mapping ``name -> float`` whose keys are in ``known``, as a sorted tuple of pairs.

    Parameters
    ----------
    name : str
        Argument name for the message.
    value : mapping or None
        None gives ``()``.
    known : collection of str
        Accepted keys (e.g. a model's state names); empty accepts any string.
    accepted_value : str
        How the accepted values are described in the message.
    check : callable float -> bool, optional
        Test of each value; default ``finite and >= 0``.
    """
    if value is None:
        return ()
    if not isinstance(value, Mapping):
        raise ConfigError(f"{name} = {value!r}; accepted: mapping name -> float")
    check = check or (lambda v: math.isfinite(v) and v >= 0)
    out = []
    for key, raw in value.items():
        if not isinstance(key, str) or (known and key not in known):
            listed = ", ".join(sorted(known)) if known else "str"
            raise ConfigError(f"{name}: key {key!r}; accepted: {listed}")
        v = _real(f"{name}[{key!r}]", raw, "", accepted_value)
        if not check(v):
            raise ConfigError(f"{name}[{key!r}] = {raw!r}; accepted: {accepted_value}")
        out.append((key, v))
    return tuple(sorted(out))


def instance_of(name: str, value: object, types: type | tuple[type, ...], accepted: str | None = None) -> object:
    """``isinstance(value, types)``; the message names the type found."""
    if not isinstance(value, types):
        if accepted is None:
            tt = types if isinstance(types, tuple) else (types,)
            accepted = " or ".join(t.__name__ for t in tt)
        raise ConfigError(f"{name} of type {type(value).__name__}; accepted: {accepted}")
    return value
