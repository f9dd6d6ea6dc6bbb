"""Parameter sets of Zhang (2014), loaded from the TOML files in ``params/``.

Each dissertation table has one TOML file and one frozen dataclass here:

- ``"motorcycle"``: ``table_2_1_motorcycle.toml`` -> :class:`MotorcycleParams`
- ``"coupled_tire"``: ``sec_2_6_1_coupled_tire.toml`` -> :class:`CoupledTireParams`
- ``"bikebot"``: ``table_3_1_bikebot.toml`` -> :class:`BikebotParams`
- ``"psecr"``: ``table_4_1_psecr.toml`` -> :class:`PSECRParams`
- ``"beam_spring"``: ``table_4_2_beam_spring.toml`` -> :class:`BeamSpringParams`
- ``"rider_sensing"``: ``table_5_1_rider_sensing.toml`` -> :class:`RiderSensingParams`
- ``"rider_bicycle"``: ``table_6_1_rider_bicycle.toml`` -> :class:`RiderBicycleParams`

A file stores every value in the unit printed in the dissertation (deg, mm,
MPa, ...) together with its source and, where a value was assumed or a choice
was made, a note. The loader converts to SI, so every dataclass field is in
SI units with angles in radians. Provenance (printed value and unit, source,
note) is kept in a read-only mapping beside the fields, never as a field, so
that code iterating :func:`dataclasses.fields` or :meth:`as_dict` only ever
sees plain numbers.

Validation lives in ``__post_init__`` and is driven by field metadata (unit,
accepted range, open/closed ends) plus a short declarative list of relations
between fields, so ``dataclasses.replace(p, m=-1.0)`` raises as well.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar, NamedTuple, TypeVar

import numpy as np

from singletrack.errors import ConfigError

__all__ = [
    "PARAMS_DIR",
    "ParamInfo",
    "Relation",
    "ParamSet",
    "MotorcycleParams",
    "CoupledTireParams",
    "BikebotParams",
    "PSECRParams",
    "BeamSpringParams",
    "RiderSensingParams",
    "RiderBicycleParams",
    "available_param_sets",
    "load_params",
    "motorcycle_params",
    "coupled_tire_params",
    "bikebot_params",
    "psecr_params",
    "beam_spring_params",
    "rider_sensing_params",
    "rider_bicycle_params",
]

#: Folder holding the packaged TOML parameter files.
PARAMS_DIR: Path = Path(__file__).resolve().parent.parent / "params"

_INF = math.inf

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

# Units shown in messages instead of the SI unit (value converted back).
_DISPLAY_FACTOR: Mapping[str, float] = MappingProxyType({"deg": math.pi / 180.0})

_VALUE_KEYS = frozenset({"value", "unit", "source", "note"})
_META_KEYS = frozenset({"table", "title", "note"})
_TOP_KEYS = frozenset({"meta", "values"})


def _param(
    unit: str,
    lo: float = 0.0,
    hi: float = _INF,
    *,
    open: bool | tuple[bool, bool] = True,
    display: str | None = None,
    integer: bool = False,
    doc: str = "",
) -> Any:
    """Declare a parameter field with its SI unit and accepted range.

    Parameters
    ----------
    unit : str
        SI unit of the stored value (``"1"`` for dimensionless).
    lo, hi : float
        Ends of the accepted range, in the SI unit.
    open : bool or (bool, bool)
        Whether the lower/upper end is excluded. A single bool applies to both.
    display : str, optional
        Unit to show in messages (``"deg"`` for angles stored in rad).
    integer : bool
        The value must be an integer (e.g. a count).
    doc : str
        One-line meaning, shown by :meth:`ParamSet.describe`.
    """
    ends = (open, open) if isinstance(open, bool) else tuple(open)
    return field(
        metadata=MappingProxyType(
            {
                "unit": unit,
                "range": (float(lo), float(hi)),
                "open": ends,
                "display": display,
                "integer": integer,
                "doc": doc,
            }
        )
    )


class Relation(NamedTuple):
    """A declarative constraint between fields of one parameter set.

    Attributes
    ----------
    text : str
        The constraint as shown in error messages, e.g. ``"l_b < l"``.
    keys : tuple of str
        Fields whose values are reported when it fails.
    holds : callable
        ``holds(params) -> bool``; true when the constraint is satisfied.
    """

    text: str
    keys: tuple[str, ...]
    holds: Callable[[Any], bool]


@dataclass(frozen=True)
class ParamInfo:
    """Provenance of one parameter as read from its file.

    Attributes
    ----------
    printed_value : float
        Value in the file, in ``printed_unit``.
    printed_unit : str
        Unit written in the file (the unit the dissertation prints).
    source : str
        Table, equation or text passage the value comes from, ``"assumed"``
        for values the dissertation does not give, ``"override"`` for values
        replaced by the caller.
    note : str
        Why the value was assumed or how an ambiguity was resolved ("" if none).
    """

    printed_value: float
    printed_unit: str
    source: str
    note: str = ""


def _fmt(x: float) -> str:
    return f"{x:.6g}" if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def _range_text(meta: Mapping[str, Any]) -> str:
    lo, hi = meta["range"]
    lo_open, hi_open = meta["open"]
    unit = meta["unit"]
    disp = meta["display"]
    if disp is not None:
        f = _DISPLAY_FACTOR[disp]
        lo, hi, unit = lo / f, hi / f, disp
    text = f"{'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
    return text if unit == "1" else f"{text} {unit}"


def _value_text(value: Any, meta: Mapping[str, Any]) -> str:
    unit = meta["unit"]
    text = repr(value) if unit == "1" else f"{value!r} {unit}"
    disp = meta["display"]
    if disp is not None and isinstance(value, float) and math.isfinite(value):
        text += f" ({_fmt(value / _DISPLAY_FACTOR[disp])} {disp})"
    return text


_P = TypeVar("_P", bound="ParamSet")


@dataclass(frozen=True)
class ParamSet:
    """Base of the parameter dataclasses: validation, units and provenance.

    Subclasses declare their fields with units and ranges in the field
    metadata, set ``_TABLE`` (e.g. ``"Table 2.1"``) and optionally
    ``_RELATIONS``. All stored values are SI (angles in rad).
    """

    _TABLE: ClassVar[str] = ""
    _RELATIONS: ClassVar[tuple[Relation, ...]] = ()
    # Provenance as (key, ParamInfo) pairs, attached per instance by load_params
    # (not a field). A tuple, not a mappingproxy, so instances pickle and copy.
    _info: ClassVar[tuple[tuple[str, ParamInfo], ...] | None] = None

    def __post_init__(self) -> None:
        where = self._TABLE or type(self).__name__
        for f in dataclasses.fields(self):
            meta = f.metadata
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ConfigError(
                    f"{where}: parameter {f.name!r} = {value!r} is not a real number "
                    f"(type {type(value).__name__}); accepted: a finite number in "
                    f"{_range_text(meta)}"
                )
            try:
                as_float = float(value)
            except OverflowError:
                as_float = math.inf if value > 0 else -math.inf
            if meta["integer"]:
                if not as_float.is_integer():
                    raise ConfigError(
                        f"{where}: parameter {f.name!r} = {value!r} is not an integer; "
                        f"accepted: an integer in {_range_text(meta)}"
                    )
                value = int(value)
            else:
                value = as_float
            # Plain Python numbers only, so CasADi never sees numpy scalars.
            object.__setattr__(self, f.name, value)
            lo, hi = meta["range"]
            lo_open, hi_open = meta["open"]
            below = value < lo or (lo_open and value == lo)
            above = value > hi or (hi_open and value == hi)
            if not math.isfinite(value) or below or above:
                raise ConfigError(
                    f"{where}: parameter {f.name!r} = {_value_text(value, meta)} is outside "
                    f"the accepted range {_range_text(meta)}"
                )
        for rel in self._RELATIONS:
            if not rel.holds(self):
                shown = ", ".join(
                    f"{k} = {_value_text(getattr(self, k), self._meta(k))}" for k in rel.keys
                )
                raise ConfigError(
                    f"{where}: parameters violate the constraint {rel.text!r} ({shown})"
                )

    # -- metadata ---------------------------------------------------------
    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """Names of the parameters, in declaration order.

        Returns
        -------
        tuple of str
        """
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def table(cls) -> str:
        """Dissertation table (or section) the parameter set comes from.

        Returns
        -------
        str
            E.g. ``"Table 2.1"``.
        """
        return cls._TABLE

    @classmethod
    def _meta(cls, key: str) -> Mapping[str, Any]:
        for f in dataclasses.fields(cls):
            if f.name == key:
                return f.metadata
        raise ConfigError(
            f"{cls._TABLE}: unknown parameter {key!r}; accepted keys: {', '.join(cls.keys())}"
        )

    @classmethod
    def unit(cls, key: str) -> str:
        """SI unit of the stored value of ``key`` (``"1"`` if dimensionless).

        Parameters
        ----------
        key : str
            Parameter name.

        Returns
        -------
        str

        Raises
        ------
        ConfigError
            If ``key`` is not a parameter of this set.
        """
        return cls._meta(key)["unit"]

    @classmethod
    def accepted_range(cls, key: str) -> str:
        """Accepted range of ``key`` as text, e.g. ``"(0, 90) deg"``.

        Parameters
        ----------
        key : str
            Parameter name.

        Returns
        -------
        str
        """
        return _range_text(cls._meta(key))

    def info(self, key: str) -> ParamInfo | None:
        """Provenance of ``key`` as loaded from its file.

        Parameters
        ----------
        key : str
            Parameter name.

        Returns
        -------
        ParamInfo or None
            ``None`` when the instance was built directly (constructor or
            :func:`dataclasses.replace`) rather than by :func:`load_params`.
        """
        self._meta(key)
        info = self._info
        return None if info is None else dict(info)[key]

    def source(self, key: str) -> str:
        """Where the value of ``key`` comes from.

        Parameters
        ----------
        key : str
            Parameter name.

        Returns
        -------
        str
            E.g. ``"Table 2.1"``, ``"assumed"``, ``"override"``; ``"unknown"``
            for an instance not built by :func:`load_params`.
        """
        info = self.info(key)
        return "unknown" if info is None else info.source

    def note(self, key: str) -> str:
        """Note attached to ``key`` (why assumed, which choice was made).

        Parameters
        ----------
        key : str
            Parameter name.

        Returns
        -------
        str
            ``""`` if there is none.
        """
        info = self.info(key)
        return "" if info is None else info.note

    def as_dict(self) -> dict[str, float]:
        """Values by name, SI units (angles in rad).

        Returns
        -------
        dict of str to float
            A new dict; integer counts stay ``int``.
        """
        return {k: getattr(self, k) for k in self.keys()}

    def describe(self) -> list[dict[str, Any]]:
        """One row per parameter: key, SI value and unit, source and note.

        Returns
        -------
        list of dict
            Rows with keys ``key, value, unit, source, note, doc``.
        """
        return [
            {
                "key": k,
                "value": getattr(self, k),
                "unit": self.unit(k),
                "source": self.source(k),
                "note": self.note(k),
                "doc": self._meta(k)["doc"],
            }
            for k in self.keys()
        ]

    def with_overrides(self: _P, **overrides: float) -> _P:
        """Copy with some values replaced, validated, provenance kept.

        Parameters
        ----------
        **overrides : float
            New values in SI units (angles in rad).

        Returns
        -------
        ParamSet
            A new instance of the same class; replaced keys get source
            ``"override"``.

        Raises
        ------
        ConfigError
            For an unknown key or a non-physical value.
        """
        _check_known(type(self), overrides, self._TABLE)
        new = dataclasses.replace(self, **overrides)
        if self._info is not None:
            info = dict(self._info)
            for k, v in overrides.items():
                info[k] = ParamInfo(v, self.unit(k), "override", info[k].note)
            object.__setattr__(new, "_info", tuple(info.items()))
        return new


def _check_known(cls: type[ParamSet], keys: Mapping[str, Any], where: str) -> None:
    unknown = sorted(set(keys) - set(cls.keys()))
    if unknown:
        raise ConfigError(
            f"{where}: unknown parameter(s) {', '.join(map(repr, unknown))}; "
            f"accepted keys: {', '.join(cls.keys())}"
        )


# -- Table 2.1 ------------------------------------------------------------------
def _inertia_realizable(p: MotorcycleParams) -> bool:
    # Rear-frame inertia about B with I_xy = I_yz = 0 (lateral symmetry). A rigid
    # body needs a positive-definite tensor whose principal moments obey the
    # triangle inequality (each is at most the sum of the other two).
    tensor = np.array([[p.I_xx, 0.0, -p.I_xz], [0.0, p.I_yy, 0.0], [-p.I_xz, 0.0, p.I_zz]])
    eig = np.linalg.eigvalsh(tensor)
    tol = 1e-12 * float(eig.max())
    return bool(eig.min() > 0.0 and eig[2] <= eig[0] + eig[1] + tol)


@dataclass(frozen=True)
class MotorcycleParams(ParamSet):
    """Racing-motorcycle parameters of Ch.2 (Table 2.1 plus documented assumptions).

    All values SI, angles in rad. Body axes follow SAE (x forward, y right,
    z down). See ``params/table_2_1_motorcycle.toml`` for the source and the
    note of every value; in particular the cornering and camber stiffnesses
    are swapped with respect to the printed table, and ``lambda_gm`` is an
    angle whose ratio :attr:`lambda_gm_ratio` enters (2.28)-(2.30).

    Attributes
    ----------
    m : float
        Mass of the motorcycle, kg.
    l_b : float
        Horizontal distance from the rear contact point C2 to the mass centre B, m.
    l : float
        Wheelbase, m.
    l_t : float
        Front trail, m.
    h_b : float
        Height of B, m.
    xi : float
        Caster angle, rad (printed 26.1 deg).
    R_t : float
        Wheel radius, m.
    lambda_sm : float
        Longitudinal slip ratio at peak force, 1.
    lambda_gm : float
        Side-slip angle at peak force, rad (printed 6 deg).
    mu_m_printed : float
        Printed ``mu_m = 3``; not a friction coefficient, unused by the models.
    k_lambda : float
        Longitudinal slip stiffness, N per unit slip ratio.
    k_gamma : float
        Cornering stiffness, N/rad (printed in the k_phi_b column).
    k_phi : float
        Camber stiffness (dissertation symbol k_{phi_b}), N/rad (printed in
        the k_gamma column).
    F_z_nominal : float
        Nominal tire load of the stiffnesses, N.
    g : float
        Gravitational acceleration, m/s^2 (assumed).
    I_xx, I_yy, I_zz, I_xz : float
        Rear-frame inertia about B in body axes, kg m^2 (assumed).
    J_s : float
        Steering-assembly inertia about the steering axis, kg m^2 (assumed).
    C_d : float
        Aerodynamic drag coefficient of (2.18), drag = C_d v_rx^2, kg/m (assumed).
    lambda_max : float
        x_max of (2.28) for F_x, slip ratio (assumed from Sec. 2.6.1).
    alpha_x : float
        Force fraction left at ``lambda_max``, 1 (assumed from Sec. 2.6.1).
    gamma_ratio_max : float
        x_max of (2.28) for F_y, side-slip ratio (assumed from Sec. 2.6.1).
    alpha_y : float
        Force fraction left at ``gamma_ratio_max``, 1 (assumed from Sec. 2.6.1).
    """

    _TABLE: ClassVar[str] = "Table 2.1"

    m: float = _param("kg", doc="mass")
    l_b: float = _param("m", doc="horizontal distance C2 to mass centre B")
    l: float = _param("m", doc="wheelbase")
    l_t: float = _param("m", 0.0, _INF, open=(False, True), doc="front trail")
    h_b: float = _param("m", doc="height of mass centre B")
    xi: float = _param("rad", 0.0, math.pi / 2, display="deg", doc="caster angle")
    R_t: float = _param("m", doc="wheel radius")
    lambda_sm: float = _param("1", doc="slip ratio at peak longitudinal force")
    lambda_gm: float = _param("rad", 0.0, math.pi / 2, display="deg", doc="slip angle at peak lateral force")
    mu_m_printed: float = _param("1", doc="printed mu_m, unused")
    k_lambda: float = _param("N", doc="longitudinal slip stiffness")
    k_gamma: float = _param("N/rad", doc="cornering stiffness")
    k_phi: float = _param("N/rad", doc="camber stiffness")
    F_z_nominal: float = _param("N", doc="nominal load of the stiffnesses")
    g: float = _param("m/s^2", doc="gravitational acceleration")
    I_xx: float = _param("kg m^2", doc="rear-frame roll inertia about B")
    I_yy: float = _param("kg m^2", doc="rear-frame pitch inertia about B")
    I_zz: float = _param("kg m^2", doc="rear-frame yaw inertia about B")
    I_xz: float = _param("kg m^2", -_INF, _INF, doc="rear-frame roll-yaw product of inertia")
    J_s: float = _param("kg m^2", doc="steering inertia about the steering axis")
    C_d: float = _param("kg/m", 0.0, _INF, open=(False, True), doc="aerodynamic drag coefficient")
    lambda_max: float = _param("1", doc="x_max of (2.28) for F_x")
    alpha_x: float = _param("1", 0.0, 1.0, open=False, doc="alpha of (2.28) for F_x")
    gamma_ratio_max: float = _param("1", doc="x_max of (2.28) for F_y, side-slip ratio")
    alpha_y: float = _param("1", 0.0, 1.0, open=False, doc="alpha of (2.28) for F_y")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (
        Relation("l_b < l", ("l_b", "l"), lambda p: p.l_b < p.l),
        Relation("lambda_sm < lambda_max", ("lambda_sm", "lambda_max"), lambda p: p.lambda_sm < p.lambda_max),
        Relation(
            "tan(lambda_gm) < gamma_ratio_max",
            ("lambda_gm", "gamma_ratio_max"),
            lambda p: math.tan(p.lambda_gm) < p.gamma_ratio_max,
        ),
        Relation(
            "rear-frame inertia positive definite with principal moments obeying the triangle inequality",
            ("I_xx", "I_yy", "I_zz", "I_xz"),
            _inertia_realizable,
        ),
    )

    @property
    def lambda_gm_ratio(self) -> float:
        """Side-slip ratio at peak lateral force, ``tan(lambda_gm)``.

        This is the ``x_m`` of the piecewise law (2.28) for ``F_y`` in (2.30),
        which works in the side-slip ratio ``lambda_gamma = tan(gamma)``.

        Returns
        -------
        float
            Dimensionless; 0.1051 for the printed 6 deg.
        """
        return math.tan(self.lambda_gm)

    @property
    def front_static_load(self) -> float:
        """Static normal load on the front tire, ``m g l_b / l`` (2.31).

        Returns
        -------
        float
            N; 1590.4 N for Table 2.1 with g = 9.81 m/s^2.
        """
        return self.m * self.g * self.l_b / self.l

    @property
    def rear_static_load(self) -> float:
        """Static normal load on the rear tire, ``m g (l - l_b) / l`` (2.31).

        Returns
        -------
        float
            N; 1099.5 N for Table 2.1 with g = 9.81 m/s^2.
        """
        return self.m * self.g * (self.l - self.l_b) / self.l


# -- Sec. 2.6.1 -----------------------------------------------------------------
@dataclass(frozen=True)
class CoupledTireParams(ParamSet):
    """Coupled piecewise-linear tire constants of Sec. 2.6.1, eqs. (2.61)-(2.62).

    ``k_x = k_0x (a_1 lambda_gamma + 1)``, ``lambda_sm = lambda_sm0``;
    ``k_y = k_0y (a_2 lambda_s + 1) / (a_3 lambda_s + 1)``,
    ``lambda_gm = (a_3 lambda_s + 1) lambda_gm0``. All dimensionless except
    the stiffnesses.

    Attributes
    ----------
    k_0x : float
        Uncoupled longitudinal slip stiffness, N per unit slip ratio.
    k_0y : float
        Uncoupled cornering stiffness, N per unit side-slip ratio.
    a_1, a_2, a_3 : float
        Coupling coefficients, 1.
    lambda_sm0 : float
        Uncoupled peak longitudinal slip ratio, 1.
    lambda_max : float
        x_max of (2.28) for F_x, 1.
    alpha_x : float
        Force fraction left at ``lambda_max``, 1.
    lambda_gm0 : float
        Uncoupled peak side-slip ratio ``tan(gamma)``, 1.
    x_max : float
        x_max of (2.28) for F_y, side-slip ratio, 1.
    alpha_y : float
        Force fraction left at ``x_max`` (printed as a second ``alpha_x``), 1.
    """

    _TABLE: ClassVar[str] = "Sec. 2.6.1"

    k_0x: float = _param("N", doc="uncoupled longitudinal stiffness")
    k_0y: float = _param("N", doc="uncoupled cornering stiffness")
    a_1: float = _param("1", -_INF, _INF, doc="coupling coefficient of (2.61)")
    a_2: float = _param("1", -_INF, _INF, doc="coupling coefficient of (2.62)")
    a_3: float = _param("1", -_INF, _INF, doc="coupling coefficient of (2.62)")
    lambda_sm0: float = _param("1", doc="uncoupled peak slip ratio")
    lambda_max: float = _param("1", doc="x_max of (2.28) for F_x")
    alpha_x: float = _param("1", 0.0, 1.0, open=False, doc="alpha of (2.28) for F_x")
    lambda_gm0: float = _param("1", doc="uncoupled peak side-slip ratio")
    x_max: float = _param("1", doc="x_max of (2.28) for F_y")
    alpha_y: float = _param("1", 0.0, 1.0, open=False, doc="alpha of (2.28) for F_y")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (
        Relation("lambda_sm0 < lambda_max", ("lambda_sm0", "lambda_max"), lambda p: p.lambda_sm0 < p.lambda_max),
        Relation("lambda_gm0 < x_max", ("lambda_gm0", "x_max"), lambda p: p.lambda_gm0 < p.x_max),
    )


# -- Table 3.1 ------------------------------------------------------------------
@dataclass(frozen=True)
class BikebotParams(ParamSet):
    """Bikebot parameters of Ch.3 (Table 3.1), SI units, angles in rad.

    Attributes
    ----------
    m : float
        Total mass, gyro actuator included, kg.
    I_x : float
        Roll inertia about the x-axis through B, kg m^2.
    I_wx, I_wz : float
        Gyro-flywheel inertias, kg m^2 (``I_wxz = I_wz - I_wx``).
    h_b, l_b, l, l_t, R_t : float
        CoM height, CoM distance from C2, wheelbase, trail, wheel radius, m.
    xi : float
        Caster angle, rad (printed 20 deg).
    g : float
        Gravitational acceleration, m/s^2 (assumed).
    """

    _TABLE: ClassVar[str] = "Table 3.1"

    m: float = _param("kg", doc="total mass")
    I_x: float = _param("kg m^2", doc="roll inertia about B")
    I_wx: float = _param("kg m^2", doc="flywheel inertia, x")
    I_wz: float = _param("kg m^2", doc="flywheel inertia, spin axis z")
    h_b: float = _param("m", doc="height of B")
    l_b: float = _param("m", doc="horizontal distance C2 to B")
    l: float = _param("m", doc="wheelbase")
    l_t: float = _param("m", 0.0, _INF, open=(False, True), doc="trail")
    xi: float = _param("rad", 0.0, math.pi / 2, display="deg", doc="caster angle")
    R_t: float = _param("m", doc="wheel radius")
    g: float = _param("m/s^2", doc="gravitational acceleration")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (
        Relation("l_b < l", ("l_b", "l"), lambda p: p.l_b < p.l),
    )


# -- Table 4.1 ------------------------------------------------------------------
@dataclass(frozen=True)
class PSECRParams(ParamSet):
    """PSECR sensor and tire parameters of Ch.4 (Table 4.1), SI units.

    Attributes
    ----------
    E : float
        Young's modulus of the rubber, Pa (printed 11.7 MPa).
    R_o : float
        Outer radius of the rubber layer, m.
    h : float
        Half the rubber-layer thickness, m (printed 3.5 mm).
    A_s : float
        Sensor-cell area, m^2 (printed 0.16 cm^2).
    K_1, K_2, K_3, K_4 : float
        Sensor-cell gains of (4.20), V/N.
    """

    _TABLE: ClassVar[str] = "Table 4.1"

    E: float = _param("Pa", doc="Young's modulus")
    R_o: float = _param("m", doc="outer radius of the rubber layer")
    h: float = _param("m", doc="half rubber-layer thickness")
    A_s: float = _param("m^2", doc="sensor cell area")
    K_1: float = _param("V/N", doc="gain of cell 1")
    K_2: float = _param("V/N", doc="gain of cell 2")
    K_3: float = _param("V/N", doc="gain of cell 3")
    K_4: float = _param("V/N", doc="gain of cell 4")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (
        Relation("2 h < R_o", ("h", "R_o"), lambda p: 2.0 * p.h < p.R_o),
    )


# -- Table 4.2 ------------------------------------------------------------------
@dataclass(frozen=True)
class BeamSpringParams(ParamSet):
    """Beam-spring network tire parameters of Ch.4 (Table 4.2), SI units.

    Attributes
    ----------
    E, G : float
        Young's and shear moduli of the rubber, Pa (printed in MPa).
    nu : float
        Poisson's ratio, 1.
    mu : float
        Tire-road friction coefficient, 1.
    theta_0 : float
        Cross-section angle of the normal-pressure model (4.2), rad (printed 45 deg).
    R_o : float
        Outer radius of the rubber layer, m.
    c : float
        Beam side length, m (printed 0.2 cm).
    h : float
        Half the rubber-layer thickness, m (printed 0.35 cm).
    N : int
        Number of beams.
    """

    _TABLE: ClassVar[str] = "Table 4.2"

    E: float = _param("Pa", doc="Young's modulus")
    G: float = _param("Pa", doc="shear modulus")
    nu: float = _param("1", -1.0, 0.5, doc="Poisson's ratio")
    mu: float = _param("1", doc="friction coefficient")
    theta_0: float = _param("rad", 0.0, math.pi, open=(True, False), display="deg", doc="cross-section angle")
    R_o: float = _param("m", doc="outer radius of the rubber layer")
    c: float = _param("m", doc="beam side length")
    h: float = _param("m", doc="half rubber-layer thickness")
    N: int = _param("1", 1.0, _INF, open=(False, True), integer=True, doc="number of beams")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (
        Relation("2 h < R_o", ("h", "R_o"), lambda p: 2.0 * p.h < p.R_o),
    )


# -- Table 5.1 ------------------------------------------------------------------
@dataclass(frozen=True)
class RiderSensingParams(ParamSet):
    """Inertial/force sensor-fusion parameters of Ch.5 (Table 5.1), SI units.

    Attributes
    ----------
    alpha : float
        Bicycle-IMU tilt about y, rad (printed 10 deg).
    gamma : float
        Seat-rod tilt, rad (printed 20 deg).
    g : float
        Gravitational acceleration, m/s^2.
    l_s, h_s : float
        Seat position from C2, horizontal and vertical, m.
    l_b, h_b : float
        Bicycle mass centre from C2, m.
    p_x, p_z : float
        Bicycle IMU position from C2, m.
    L_1 : float
        Seat origin to JR3 sensor, m.
    L_x, L_y, L_m : float
        Load-cell spacings, m.
    Delta_T : float
        EKF sampling period, s (text below (5.16), printed 20 ms).
    """

    _TABLE: ClassVar[str] = "Table 5.1"

    alpha: float = _param("rad", -math.pi / 2, math.pi / 2, display="deg", doc="bicycle IMU tilt")
    gamma: float = _param("rad", -math.pi / 2, math.pi / 2, display="deg", doc="seat rod tilt")
    g: float = _param("m/s^2", doc="gravitational acceleration")
    l_s: float = _param("m", doc="seat horizontal distance to C2")
    h_s: float = _param("m", doc="seat vertical distance to C2")
    l_b: float = _param("m", doc="B horizontal distance to C2")
    h_b: float = _param("m", doc="B vertical distance to C2")
    p_x: float = _param("m", doc="IMU horizontal distance to C2")
    p_z: float = _param("m", doc="IMU vertical distance to C2")
    L_1: float = _param("m", doc="S to JR3 sensor")
    L_x: float = _param("m", doc="front-rear load cell distance")
    L_y: float = _param("m", doc="lateral load cell distance")
    L_m: float = _param("m", doc="S to rear load cells")
    Delta_T: float = _param("s", doc="EKF sampling period")


# -- Table 6.1 ------------------------------------------------------------------
@dataclass(frozen=True)
class RiderBicycleParams(ParamSet):
    """Rider-bicycle parameters of Ch.6 (Table 6.1), SI units, angles in rad.

    Attributes
    ----------
    m : float
        Bicycle mass, kg.
    m_h : float
        Rider-trunk point mass, kg.
    h_b : float
        Height of the bicycle mass centre, m.
    h_h : float
        Trunk mass centre H to seat, m.
    l, l_t, l_b : float
        Wheelbase, trail, horizontal distance C2 to B, m.
    c : float
        Horizontal distance C2 to H, m.
    xi : float
        Caster angle, rad (printed 0.33 rad).
    g : float
        Gravitational acceleration, m/s^2 (assumed).
    """

    _TABLE: ClassVar[str] = "Table 6.1"

    m: float = _param("kg", doc="bicycle mass")
    m_h: float = _param("kg", doc="rider trunk mass")
    h_b: float = _param("m", doc="height of B")
    h_h: float = _param("m", doc="distance H to seat")
    l: float = _param("m", doc="wheelbase")
    l_t: float = _param("m", 0.0, _INF, open=(False, True), doc="trail")
    l_b: float = _param("m", doc="horizontal distance C2 to B")
    c: float = _param("m", doc="horizontal distance C2 to H")
    xi: float = _param("rad", 0.0, math.pi / 2, display="deg", doc="caster angle")
    g: float = _param("m/s^2", doc="gravitational acceleration")

    _RELATIONS: ClassVar[tuple[Relation, ...]] = (
        Relation("l_b < l", ("l_b", "l"), lambda p: p.l_b < p.l),
    )


# -- loader -----------------------------------------------------------------------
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
    """Short keys accepted by :func:`load_params`.

    Returns
    -------
    tuple of str
    """
    return tuple(_REGISTRY)


def _resolve(name: str | os.PathLike[str]) -> tuple[Path, type[ParamSet] | None]:
    if isinstance(name, str) and name in _REGISTRY:
        entry = _REGISTRY[name]
        return PARAMS_DIR / entry.filename, entry.cls
    if isinstance(name, os.PathLike) or (
        isinstance(name, str) and (name.endswith(".toml") or os.sep in name or "/" in name)
    ):
        return Path(name), None
    raise ConfigError(
        f"load_params: name = {name!r} is neither a known parameter set nor a path to a "
        f".toml file; accepted names: {', '.join(_REGISTRY)}"
    )


def _read_value(
    cls: type[ParamSet], where: str, key: str, entry: Any
) -> tuple[float, ParamInfo]:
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


def load_params(
    name: str | os.PathLike[str], overrides: Mapping[str, float] | None = None
) -> ParamSet:
    """Load a parameter set from its TOML file, converting to SI.

    Parameters
    ----------
    name : str or os.PathLike
        A short key (see :func:`available_param_sets`: ``"motorcycle"``,
        ``"coupled_tire"``, ``"bikebot"``, ``"psecr"``, ``"beam_spring"``,
        ``"rider_sensing"``, ``"rider_bicycle"``) or a path to a TOML file
        whose ``[meta] table`` (e.g. ``"Table 2.1"``) names the set.
    overrides : mapping of str to float, optional
        Values replacing those of the file, in SI units (angles in rad);
        validated like the file's. Their source becomes ``"override"``.

    Returns
    -------
    ParamSet
        A frozen instance of the class of the set, e.g. :class:`MotorcycleParams`.

    Raises
    ------
    ConfigError
        If the file is missing or not valid TOML, the table is unknown, a key
        is unknown or missing (in the file or in ``overrides``), a value
        table lacks ``value``, ``unit`` or ``source``, a unit does not
        convert, or a value is non-numeric, non-finite or non-physical. The
        message names the file, the key, the value and the accepted range.
    """
    path, cls = _resolve(name)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"load_params: parameter file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc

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
    file_cls = _CLASS_BY_TABLE.get(table) if isinstance(table, str) else None
    if file_cls is None:
        raise ConfigError(
            f"{path}: [meta] table = {table!r} is not a known parameter table; "
            f"accepted: {', '.join(_CLASS_BY_TABLE)}"
        )
    if cls is not None and file_cls is not cls:
        raise ConfigError(
            f"{path}: [meta] table = {table!r} but {name!r} expects {cls._TABLE!r}"
        )
    cls = file_cls
    where = f"{path.name} ({table})"

    values = data.get("values")
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where}: missing [values.<key>] tables")
    _check_known(cls, values, where)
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

    if overrides:
        if not isinstance(overrides, Mapping):
            raise ConfigError(
                f"load_params: overrides = {overrides!r} must be a mapping of parameter "
                f"names to values"
            )
        _check_known(cls, overrides, f"{where} overrides")
        for key, value in overrides.items():
            kwargs[key] = value
            info[key] = ParamInfo(value, cls.unit(key), "override", info[key].note)

    try:
        params = cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{path.name}: {exc}") from None
    object.__setattr__(params, "_info", tuple(info.items()))
    return params


def _typed(params: ParamSet, cls: type[_P]) -> _P:
    if not isinstance(params, cls):  # pragma: no cover - registry guarantees it
        raise ConfigError(f"expected {cls.__name__}, got {type(params).__name__}")
    return params


def motorcycle_params(**overrides: float) -> MotorcycleParams:
    """Load the packaged ``motorcycle`` parameter set (Table 2.1).

    Parameters
    ----------
    **overrides : float
        Values replacing the file's, SI units (angles in rad).

    Returns
    -------
    MotorcycleParams

    Raises
    ------
    ConfigError
        For an unknown key or a non-physical value.
    """
    return _typed(load_params("motorcycle", overrides), MotorcycleParams)


def coupled_tire_params(**overrides: float) -> CoupledTireParams:
    """Load the packaged ``coupled_tire`` parameter set (Sec. 2.6.1).

    Parameters
    ----------
    **overrides : float
        Values replacing the file's, SI units (angles in rad).

    Returns
    -------
    CoupledTireParams

    Raises
    ------
    ConfigError
        For an unknown key or a non-physical value.
    """
    return _typed(load_params("coupled_tire", overrides), CoupledTireParams)


def bikebot_params(**overrides: float) -> BikebotParams:
    """Load the packaged ``bikebot`` parameter set (Table 3.1).

    Parameters
    ----------
    **overrides : float
        Values replacing the file's, SI units (angles in rad).

    Returns
    -------
    BikebotParams

    Raises
    ------
    ConfigError
        For an unknown key or a non-physical value.
    """
    return _typed(load_params("bikebot", overrides), BikebotParams)


def psecr_params(**overrides: float) -> PSECRParams:
    """Load the packaged ``psecr`` parameter set (Table 4.1).

    Parameters
    ----------
    **overrides : float
        Values replacing the file's, SI units (angles in rad).

    Returns
    -------
    PSECRParams

    Raises
    ------
    ConfigError
        For an unknown key or a non-physical value.
    """
    return _typed(load_params("psecr", overrides), PSECRParams)


def beam_spring_params(**overrides: float) -> BeamSpringParams:
    """Load the packaged ``beam_spring`` parameter set (Table 4.2).

    Parameters
    ----------
    **overrides : float
        Values replacing the file's, SI units (angles in rad).

    Returns
    -------
    BeamSpringParams

    Raises
    ------
    ConfigError
        For an unknown key or a non-physical value.
    """
    return _typed(load_params("beam_spring", overrides), BeamSpringParams)


def rider_sensing_params(**overrides: float) -> RiderSensingParams:
    """Load the packaged ``rider_sensing`` parameter set (Table 5.1).

    Parameters
    ----------
    **overrides : float
        Values replacing the file's, SI units (angles in rad).

    Returns
    -------
    RiderSensingParams

    Raises
    ------
    ConfigError
        For an unknown key or a non-physical value.
    """
    return _typed(load_params("rider_sensing", overrides), RiderSensingParams)


def rider_bicycle_params(**overrides: float) -> RiderBicycleParams:
    """Load the packaged ``rider_bicycle`` parameter set (Table 6.1).

    Parameters
    ----------
    **overrides : float
        Values replacing the file's, SI units (angles in rad).

    Returns
    -------
    RiderBicycleParams

    Raises
    ------
    ConfigError
        For an unknown key or a non-physical value.
    """
    return _typed(load_params("rider_bicycle", overrides), RiderBicycleParams)
