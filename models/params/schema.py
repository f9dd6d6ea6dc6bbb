"""The schema of the parameter sets: field declaration, validation, provenance.

A parameter set is a frozen dataclass deriving from :class:`ParamSet` whose
fields are declared with :func:`param` (SI unit, accepted range, one-line
meaning). That declaration is the single source of a field's documentation:
the ``Attributes`` section of the class docstring and the rows of
:meth:`ParamSet.describe` are derived from it. Validation runs in
``__post_init__`` from the same metadata plus a short declarative list of
:class:`Relation` between fields, so ``dataclasses.replace(p, m=-1.0)`` raises
as well. Provenance (:class:`ParamInfo`) is kept beside the fields, never as
one.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, NamedTuple, TypeVar

from singletrack.errors import ConfigError

__all__ = ["ParamInfo", "Relation", "ParamSet", "param", "check_known", "overridden"]

# Units shown in messages instead of the SI unit (value converted back).
_DISPLAY_FACTOR: Mapping[str, float] = MappingProxyType({"deg": math.pi / 180.0})


def param(
    unit: str,
    lo: float = 0.0,
    hi: float = math.inf,
    *,
    doc: str,
    open: bool | tuple[bool, bool] = True,
    display: str | None = None,
    integer: bool = False,
) -> Any:
    """Declare a parameter field with its SI unit, accepted range and meaning.

    Parameters
    ----------
    unit : str
        SI unit of the stored value (``"1"`` for dimensionless).
    lo, hi : float
        Ends of the accepted range, in the SI unit. Default ``(0, inf)``.
    doc : str
        Meaning of the parameter, lower case, without the unit; it becomes
        the field's entry in the class docstring and :meth:`ParamSet.describe`.
    open : bool or (bool, bool)
        Whether the lower/upper end is excluded. A single bool applies to both.
    display : str, optional
        Unit to show in messages (``"deg"`` for angles stored in rad).
    integer : bool
        The value must be an integer (e.g. a count).

    Returns
    -------
    dataclasses.Field
        A field without default whose metadata holds the declaration.
    """
    if not doc.strip():
        raise ConfigError(f"param: doc = {doc!r}; accepted: a non-empty description of the parameter")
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


# -- text formatting -------------------------------------------------------------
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


def _attributes_section(cls: type) -> str:
    """Numpydoc ``Attributes`` entries of the fields declared in ``cls`` itself."""
    lines = ["Attributes", "----------"]
    for name, annotation in cls.__dict__.get("__annotations__", {}).items():
        declared = cls.__dict__.get(name)
        if not isinstance(declared, dataclasses.Field):
            continue  # a ClassVar such as _TABLE
        meta = declared.metadata
        unit = "dimensionless" if meta["unit"] == "1" else meta["unit"]
        lines.append(f"{name} : {annotation}")
        lines.append(f"    {meta['doc']}, {unit}; accepted {_range_text(meta)}.")
    return "\n".join(lines)


_P = TypeVar("_P", bound="ParamSet")


@dataclass(frozen=True)
class ParamSet:
    """Base of the parameter dataclasses: validation, units and provenance.

    Subclasses are ``@dataclass(frozen=True)``, declare their fields with
    :func:`param`, set ``_TABLE`` (e.g. ``"Table 2.1"``) and optionally
    ``_RELATIONS``. All stored values are SI (angles in rad). The
    ``Attributes`` section of a subclass docstring is generated from the
    field declarations.
    """

    _TABLE: ClassVar[str] = ""
    _RELATIONS: ClassVar[tuple[Relation, ...]] = ()
    # Provenance as (key, ParamInfo) pairs, attached per instance by from_values
    # (not a field). A tuple, not a mappingproxy, so instances pickle and copy.
    _info: ClassVar[tuple[tuple[str, ParamInfo], ...] | None] = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        # Runs before @dataclass: the declared Field objects are still class attributes.
        head = inspect.cleandoc(cls.__doc__ or cls.__name__)
        cls.__doc__ = f"{head}\n\n{_attributes_section(cls)}\n"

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

    @classmethod
    def from_values(cls: type[_P], values: Mapping[str, Any], info: Mapping[str, ParamInfo] | None = None) -> _P:
        """Build and validate an instance, attaching the provenance of its values.

        Parameters
        ----------
        values : mapping of str to float
            Every parameter, SI units (angles in rad).
        info : mapping of str to ParamInfo, optional
            Provenance by key; ``None`` leaves the instance without provenance,
            as the constructor does.

        Returns
        -------
        ParamSet
            A frozen instance of ``cls``.

        Raises
        ------
        ConfigError
            For an unknown key or a non-physical value.
        """
        check_known(cls, values, cls._TABLE)
        params = cls(**values)
        if info is not None:
            object.__setattr__(params, "_info", tuple(info.items()))
        return params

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
            :func:`dataclasses.replace`) rather than by the loader.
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
            for an instance not built by the loader.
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
        """One row per parameter: key, SI value and unit, source, note and meaning.

        Returns
        -------
        list of dict
            Rows with keys ``key, value, unit, source, note, doc``; ``doc`` is
            the ``doc`` of the field declaration (:func:`param`).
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
        check_known(type(self), overrides, self._TABLE)
        info = None if self._info is None else overridden(type(self), dict(self._info), overrides)
        return self.from_values({**self.as_dict(), **overrides}, info)


def check_known(cls: type[ParamSet], keys: Mapping[str, Any], where: str) -> None:
    """Raise unless every key of ``keys`` is a parameter of ``cls``.

    Parameters
    ----------
    cls : type of ParamSet
        The parameter set.
    keys : mapping
        Keys to check (a file's values, overrides).
    where : str
        Prefix of the message (table, file).

    Raises
    ------
    ConfigError
        Naming the unknown keys and the accepted ones.
    """
    unknown = sorted(set(keys) - set(cls.keys()))
    if unknown:
        raise ConfigError(
            f"{where}: unknown parameter(s) {', '.join(map(repr, unknown))}; "
            f"accepted keys: {', '.join(cls.keys())}"
        )


def overridden(
    cls: type[ParamSet], info: Mapping[str, ParamInfo], overrides: Mapping[str, float]
) -> dict[str, ParamInfo]:
    """Provenance after replacing values: an overridden key gets source ``"override"``.

    Parameters
    ----------
    cls : type of ParamSet
        The parameter set (for the units).
    info : mapping of str to ParamInfo
        Provenance before the overrides.
    overrides : mapping of str to float
        The replaced values, SI units.

    Returns
    -------
    dict of str to ParamInfo
        A new mapping; each overridden key keeps its note.
    """
    out = dict(info)
    for k, v in overrides.items():
        out[k] = ParamInfo(v, cls.unit(k), "override", out[k].note)
    return out
