"""Loading a parameter set from its TOML file, converting to SI.

A file stores every value in the unit printed in the dissertation (deg, mm,
MPa, ...) together with its source and, where a value was assumed or a choice
was made, a note. :func:`load` converts to SI (angles in rad), validates, and
attaches the provenance (:class:`~singletrack.models.params.schema.ParamInfo`)
to the instance.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

from singletrack._validate import instance_of
from singletrack.errors import ConfigError
from singletrack.models.params.schema import ParamInfo, ParamSet, check_known, overridden
from singletrack.models.params.sets import (
    BeamSpringParams,
    BikebotParams,
    CoupledTireParams,
    MotorcycleParams,
    PSECRParams,
    RiderBicycleParams,
    RiderSensingParams,
)

__all__ = ["PARAMS_DIR", "available_param_sets", "load", "load_params", "motorcycle_params", "coupled_tire_params"]

#: Folder holding the packaged TOML parameter files (``params/`` at the package root).
PARAMS_DIR: Path = Path(__file__).resolve().parents[2] / "params"

# Unit accepted in a file -> (SI unit of the dataclass field, factor to SI).
_UNITS: Mapping[str, tuple[str, float]] = MappingProxyType(
    {
        "1": ("1", 1.0),
        "kg": ("kg", 1.0),
        "m": ("m", 1.0),
        "cm": ("m", 1e-2),
        "mm": ("m", 1e-3),
        "rad": ("rad", 1.0),
        "deg": ("rad", math.pi / 180.0),
        "s": ("s", 1.0),
        "ms": ("s", 1e-3),
        "N": ("N", 1.0),
        "N/rad": ("N/rad", 1.0),
        "kg m^2": ("kg m^2", 1.0),
        "kg/m": ("kg/m", 1.0),
        "m/s^2": ("m/s^2", 1.0),
        "Pa": ("Pa", 1.0),
        "kPa": ("Pa", 1e3),
        "MPa": ("Pa", 1e6),
        "m^2": ("m^2", 1.0),
        "cm^2": ("m^2", 1e-4),
        "mm^2": ("m^2", 1e-6),
        "V/N": ("V/N", 1.0),
    }
)

_VALUE_KEYS = frozenset({"value", "unit", "source", "note"})
_META_KEYS = frozenset({"table", "title", "note"})
_TOP_KEYS = frozenset({"meta", "values"})


class _Entry(NamedTuple):
    cls: type[ParamSet]
    filename: str


_REGISTRY: Mapping[str, _Entry] = MappingProxyType(
    {
        "motorcycle": _Entry(MotorcycleParams, "table_2_1_motorcycle.toml"),
        "coupled_tire": _Entry(CoupledTireParams, "sec_2_6_1_coupled_tire.toml"),
        "bikebot": _Entry(BikebotParams, "table_3_1_bikebot.toml"),
        "psecr": _Entry(PSECRParams, "table_4_1_psecr.toml"),
        "beam_spring": _Entry(BeamSpringParams, "table_4_2_beam_spring.toml"),
        "rider_sensing": _Entry(RiderSensingParams, "table_5_1_rider_sensing.toml"),
        "rider_bicycle": _Entry(RiderBicycleParams, "table_6_1_rider_bicycle.toml"),
    }
)
_CLASS_BY_TABLE: Mapping[str, type[ParamSet]] = MappingProxyType(
    {e.cls._TABLE: e.cls for e in _REGISTRY.values()}
)


def available_param_sets() -> tuple[str, ...]:
    """Short keys accepted by :func:`load` (and :func:`load_params`).

    Returns
    -------
    tuple of str
        ``"motorcycle", "coupled_tire", "bikebot", "psecr", "beam_spring",
        "rider_sensing", "rider_bicycle"``.
    """
    return tuple(_REGISTRY)


def _is_path(name: object) -> bool:
    return isinstance(name, os.PathLike) or (
        isinstance(name, str) and (name.endswith(".toml") or os.sep in name or "/" in name)
    )


def _resolve(
    kind: str | os.PathLike[str], path: str | os.PathLike[str] | None
) -> tuple[Path, type[ParamSet] | None]:
    """File to read and the class it must hold (``None``: the file's ``[meta] table`` decides)."""
    if isinstance(kind, str) and kind in _REGISTRY:
        entry = _REGISTRY[kind]
        return (PARAMS_DIR / entry.filename if path is None else Path(path)), entry.cls
    if _is_path(kind) and path is None:
        return Path(kind), None
    if _is_path(kind):
        raise ConfigError(
            f"load: kind = {str(kind)!r} is a path and path = {str(path)!r} is given too; "
            f"accepted: a path as kind, or a set name as kind with a path"
        )
    raise ConfigError(
        f"load: kind = {kind!r} is neither a known parameter set nor a path to a "
        f".toml file; accepted names: {', '.join(_REGISTRY)}"
    )


def _read_value(cls: type[ParamSet], where: str, key: str, entry: Any) -> tuple[float, ParamInfo]:
    if not isinstance(entry, Mapping):
        raise ConfigError(
            f"{where}: [values.{key}] must be a table with keys value, unit, source "
            f"(and optional note), got {entry!r}"
        )
    extra = sorted(set(entry) - _VALUE_KEYS)
    if extra:
        raise ConfigError(
            f"{where}: [values.{key}] has unknown field(s) {', '.join(map(repr, extra))}; "
            f"accepted fields: value, unit, source, note"
        )
    for required in ("value", "unit", "source"):
        if required not in entry:
            raise ConfigError(f"{where}: [values.{key}] is missing its {required!r}")
    value, unit, source = entry["value"], entry["unit"], entry["source"]
    note = entry.get("note", "")
    if not isinstance(source, str) or not source.strip():
        raise ConfigError(f"{where}: [values.{key}] source = {source!r} must be a non-empty string")
    if not isinstance(note, str):
        raise ConfigError(f"{where}: [values.{key}] note = {note!r} must be a string")
    if "assumed" in source.lower() and not note.strip():
        raise ConfigError(
            f"{where}: [values.{key}] is assumed (source = {source!r}) but has no note "
            f"saying why; add note = \"...\""
        )
    si_unit = cls.unit(key)
    if unit not in _UNITS or _UNITS[unit][0] != si_unit:
        accepted = sorted(u for u, (si, _) in _UNITS.items() if si == si_unit)
        raise ConfigError(
            f"{where}: [values.{key}] unit = {unit!r} does not convert to {si_unit!r}; "
            f"accepted units: {', '.join(accepted)}"
        )
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(
            f"{where}: parameter {key!r} value = {value!r} is not a number; "
            f"accepted: a finite number in {cls.accepted_range(key)}"
        )
    factor = _UNITS[unit][1]
    si_value: float = value if (factor == 1.0 and isinstance(value, int)) else value * factor
    if factor != 1.0 and math.log10(factor).is_integer() and math.isfinite(si_value):
        # Decimal prefixes only: drop the binary noise of the product, so that
        # 0.35 cm gives 0.0035 m and not 0.0034999999999999996 m.
        si_value = float(f"{si_value:.15g}")
    return si_value, ParamInfo(value, unit, source, note)


def _read_file(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"load: parameter file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc


def _file_class(path: Path, data: Mapping[str, Any], expected: type[ParamSet] | None) -> type[ParamSet]:
    """The class named by the file's ``[meta] table``, checked against ``expected``."""
    extra = sorted(set(data) - _TOP_KEYS)
    if extra:
        raise ConfigError(
            f"{path}: unknown top-level key(s) {', '.join(map(repr, extra))}; accepted: meta, values"
        )
    meta = data.get("meta")
    if not isinstance(meta, Mapping) or "table" not in meta:
        raise ConfigError(f"{path}: missing [meta] table = \"...\" naming the dissertation table")
    extra = sorted(set(meta) - _META_KEYS)
    if extra:
        raise ConfigError(
            f"{path}: [meta] has unknown key(s) {', '.join(map(repr, extra))}; "
            f"accepted: {', '.join(sorted(_META_KEYS))}"
        )
    table = meta["table"]
    cls = _CLASS_BY_TABLE.get(table) if isinstance(table, str) else None
    if cls is None:
        raise ConfigError(
            f"{path}: [meta] table = {table!r} is not a known parameter table; "
            f"accepted: {', '.join(_CLASS_BY_TABLE)}"
        )
    if expected is not None and cls is not expected:
        raise ConfigError(f"{path}: [meta] table = {table!r} but the set expects {expected._TABLE!r}")
    return cls


def load(
    kind: str | os.PathLike[str], path: str | os.PathLike[str] | None = None, **overrides: float
) -> ParamSet:
    """Load a parameter set from its TOML file, converting to SI.

    Parameters
    ----------
    kind : str or os.PathLike
        A short key of :func:`available_param_sets` (``"motorcycle"``,
        ``"coupled_tire"``, ``"bikebot"``, ``"psecr"``, ``"beam_spring"``,
        ``"rider_sensing"``, ``"rider_bicycle"``), or a path to a TOML file
        whose ``[meta] table`` (e.g. ``"Table 2.1"``) names the set.
    path : str or os.PathLike, optional
        With a key as ``kind``: the file to read instead of the packaged one;
        its ``[meta] table`` must be the set's.
    **overrides : float
        Values replacing those of the file, in SI units (angles in rad);
        validated like the file's. Their source becomes ``"override"``.

    Returns
    -------
    ParamSet
        A frozen instance of the class of the set, e.g. ``MotorcycleParams``.

    Raises
    ------
    ConfigError
        If the file is missing or not valid TOML, the table is unknown or not
        the one of ``kind``, a key is unknown or missing (in the file or in
        ``overrides``), a value table lacks ``value``, ``unit`` or ``source``,
        a unit does not convert, or a value is non-numeric, non-finite or
        non-physical. The message names the file, the key, the value and the
        accepted range.
    """
    file, expected = _resolve(kind, path)
    data = _read_file(file)
    cls = _file_class(file, data, expected)
    where = f"{file.name} ({cls._TABLE})"

    values = data.get("values")
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where}: missing [values.<key>] tables")
    check_known(cls, values, where)
    missing = [k for k in cls.keys() if k not in values]
    if missing:
        raise ConfigError(
            f"{where}: missing parameter(s) {', '.join(map(repr, missing))}; "
            f"required keys: {', '.join(cls.keys())}"
        )
    kwargs: dict[str, Any] = {}
    info: dict[str, ParamInfo] = {}
    for key in cls.keys():
        kwargs[key], info[key] = _read_value(cls, where, key, values[key])
    check_known(cls, overrides, f"{where} overrides")
    try:
        return cls.from_values({**kwargs, **overrides}, overridden(cls, info, overrides))
    except ConfigError as exc:
        raise ConfigError(f"{file.name}: {exc}") from None


def load_params(name: str | os.PathLike[str], overrides: Mapping[str, float] | None = None) -> ParamSet:
    """:func:`load` with the overrides given as a mapping.

    Parameters
    ----------
    name : str or os.PathLike
        ``kind`` of :func:`load`: a short key or a path to a TOML file.
    overrides : mapping of str to float, optional
        Values replacing the file's, SI units (angles in rad).

    Returns
    -------
    ParamSet
    """
    return load(name, **instance_of("load_params: overrides", overrides or {}, Mapping, "a mapping name -> value"))


def motorcycle_params(**overrides: float) -> MotorcycleParams:
    """``load("motorcycle", **overrides)``: Table 2.1, overrides in SI units.

    Returns
    -------
    MotorcycleParams
    """
    return load("motorcycle", **overrides)  # type: ignore[return-value]


def coupled_tire_params(**overrides: float) -> CoupledTireParams:
    """``load("coupled_tire", **overrides)``: Sec. 2.6.1, overrides dimensionless or N.

    Returns
    -------
    CoupledTireParams
    """
    return load("coupled_tire", **overrides)  # type: ignore[return-value]
