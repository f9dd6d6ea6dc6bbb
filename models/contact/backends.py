"""Solver backends of the contact problems: a name -> solver function registry.

In the manner of qpsolvers (``available_solvers``, ``solve_qp(..., solver=name)``),
each solve path of :func:`~singletrack.models.contact.tangential.solve_tangential`
and :func:`~singletrack.models.contact.network.solve_network` is a `Backend`: a
name, the function that runs it, and the optional packages it imports.  A
`BackendRegistry` maps names to backends; asking it for an unknown name, or for
a backend whose optional packages are not installed, raises a
`~singletrack.errors.ConfigError` that lists the accepted names or the missing
packages and the pip extra that installs them.  Registries are immutable and
built once at import (no global mutable state).

Also here: :func:`merge_options` (an options dataclass with keyword overrides,
unknown keywords rejected) and :func:`solve_qp`, the one call into qpsolvers.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from singletrack._validate import instance_of, one_of
from singletrack.errors import ConfigError

__all__ = ["Backend", "BackendRegistry", "merge_options", "solve_qp", "DEFAULT_TOL", "OSQP_MAX_ITER"]

DEFAULT_TOL = 1e-10
"""Default solver tolerance of the contact solves: OSQP's eps_abs/eps_rel, Clarabel's
gap and feasibility tolerances, the CG KKT test (relative to the displacement scale)
and the PGS step (relative to max mu fz_i).  At 1e-10 the stick sets of the
Cattaneo-Mindlin benchmark agree cell for cell between independent methods (CG and
the active-set LCP)."""

OSQP_MAX_ITER = 200_000
"""OSQP iteration cap of :func:`solve_qp`.  OSQP (ADMM) needs many iterations to
reach the contact problems' 1e-10 tolerance on badly scaled compliances (m/N ~
1e-9); the cap only guards a divergent run, the tolerance ends a normal one."""


def _installed(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


@dataclass(frozen=True)
class Backend:
    """One solve path.

    Attributes
    ----------
    name : str
        The name a caller selects it by.
    solve : callable
        The solver function; its signature is the registry's (see the user).
    requires : tuple of str
        Importable modules it needs beyond the core dependencies.
    extra : str
        The pip extra of singletrack that installs them (e.g. ``"convex"``).
    summary : str
        One line: what the path solves and how.
    """

    name: str
    solve: Callable
    requires: tuple[str, ...] = ()
    extra: str = ""
    summary: str = ""

    def missing(self) -> tuple[str, ...]:
        """The modules of ``requires`` that cannot be imported."""
        return tuple(m for m in self.requires if not _installed(m))


@dataclass(frozen=True)
class BackendRegistry:
    """An immutable mapping name -> `Backend`.

    Attributes
    ----------
    argument : str
        The option that selects a backend, for messages (``"TangentialOptions.method"``).
    backends : mapping str -> Backend
    aliases : mapping str -> str
        Other accepted names (e.g. a shared default value) and the backend they mean.
    """

    argument: str
    backends: Mapping[str, Backend]
    aliases: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "backends", MappingProxyType(dict(self.backends)))
        object.__setattr__(self, "aliases", MappingProxyType(dict(self.aliases)))

    def names(self) -> tuple[str, ...]:
        """All backend names, installed or not."""
        return tuple(self.backends)

    def available(self) -> tuple[str, ...]:
        """The names whose optional packages are installed."""
        return tuple(k for k, b in self.backends.items() if not b.missing())

    def missing(self) -> dict[str, tuple[str, ...]]:
        """name -> missing modules, for the backends that cannot run here."""
        return {k: m for k, b in self.backends.items() if (m := b.missing())}

    def check(self, name: str) -> str:
        """The canonical name of ``name``; ConfigError if it is not a backend of this registry."""
        one_of(self.argument, name, tuple(self.backends) + tuple(self.aliases))
        return self.aliases.get(name, name)

    def get(self, name: str) -> Backend:
        """The backend called ``name``, ready to run.

        Raises
        ------
        ConfigError
            Unknown name (the message lists the accepted ones), or a backend whose
            optional packages are not installed (the message names them and the extra).
        """
        backend = self.backends[self.check(name)]
        missing = backend.missing()
        if missing:
            hint = f"; pip install 'singletrack[{backend.extra}]'" if backend.extra else ""
            raise ConfigError(f"{self.argument} = {name!r} needs {', '.join(missing)}, not installed{hint}; "
                              f"available here: {', '.join(repr(a) for a in self.available())}")
        return backend


def merge_options(cls: type, options, overrides: Mapping[str, object], where: str):
    """An options dataclass instance with keyword overrides applied.

    Parameters
    ----------
    cls : dataclass type
        The options class (frozen).
    options : cls or None
        Base options; None gives ``cls()``.
    overrides : mapping
        Field values that replace those of ``options`` (re-validated by the class).
    where : str
        The calling function, for the message on an unknown keyword.
    """
    base = cls() if options is None else instance_of("options", options, cls)
    if not overrides:
        return base
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(overrides) - set(known))
    if unknown:
        raise ConfigError(f"{where}: unknown keyword {', '.join(map(repr, unknown))}; "
                          f"accepted: options=, {', '.join(known)}")
    return dataclasses.replace(base, **overrides)


def solve_qp(P, q, G, h, A, b, lb, ub, solver: str, tol: float):
    """``min 1/2 x'Px + q'x  s.t.  G x <= h, A x = b, lb <= x <= ub`` by qpsolvers.

    Parameters
    ----------
    P, q, G, h, A, b, lb, ub
        The problem in qpsolvers' form (None for an absent constraint).
    solver : str
        A qpsolvers backend, one of ``qpsolvers.available_solvers``.
    tol : float
        Absolute and relative tolerance passed to the solvers whose options we know
        (OSQP, Clarabel, HiGHS); others run with their defaults.

    Returns
    -------
    qpsolvers.Solution
        ``x`` is None when the solver failed.
    """
    import qpsolvers

    kw = {}
    if solver == "osqp":
        kw = dict(eps_abs=tol, eps_rel=tol, max_iter=OSQP_MAX_ITER, polishing=True, verbose=False)
    elif solver == "clarabel":
        kw = dict(tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, verbose=False)
    elif solver == "highs":
        kw = dict(dual_feasibility_tolerance=tol, primal_feasibility_tolerance=tol)
    if solver not in qpsolvers.available_solvers:
        raise ConfigError(f"solver = {solver!r}; accepted (installed QP solvers): "
                          f"{', '.join(map(repr, qpsolvers.available_solvers))}")
    prob = qpsolvers.Problem(P, q, G, h, A, b, lb, ub)
    return qpsolvers.solve_problem(prob, solver=solver, **kw)
