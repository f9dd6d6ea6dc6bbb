"""The coupled longitudinal/lateral tire model (2.61)-(2.62) of Sec. 2.6.1."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, NamedTuple

from singletrack.errors import ConfigError
from singletrack.models.tires.backend import (
    NUMPY_OPS,
    broadcast,
    check_range,
    finish,
    numeric,
    piecewise_law,
    prepare,
    smooth_abs,
    softplus,
    validate_sharpness,
)

#: ``lambda_gm`` of (2.62) is clipped at this fraction of the lateral ``x_max``.
#: (2.62) lets ``lambda_gm = (a_3 |lambda_s| + 1) lambda_gm0`` grow without bound,
#: and the law (2.28) needs ``x_m < x_max``.  With the Sec. 2.6.1 constants the
#: clip acts only for ``|lambda_s| >= (0.99/0.11 - 1)/10 = 0.8``, where the
#: lateral guard already makes F_y identically zero (it does from |lambda_s| = 0.5).
LAMBDA_GM_CLIP = 0.99



# --------------------------------------------------------------------------- #
# Coupled model (2.61)-(2.62)
# --------------------------------------------------------------------------- #
class CoupledParameters(NamedTuple):
    """Parameters of the two laws (2.28) after the coupling (2.61)-(2.62)."""

    k_x: Any
    """Longitudinal stiffness k_x, N."""
    lambda_sm: Any
    """Longitudinal peak slip lambda_sm (x_m of F_x)."""
    k_y: Any
    """Cornering stiffness k_y, N."""
    lambda_gm: Any
    """Lateral peak side slip lambda_gm (x_m of F_y)."""


_COUPLED_FIELDS = ("k_0x", "k_0y", "a_1", "a_2", "a_3", "lambda_sm0", "lambda_max",
                   "alpha_x", "lambda_gm0", "x_max", "alpha_y")


def _validate_coupled(p: Any) -> None:
    missing = [f for f in _COUPLED_FIELDS if not hasattr(p, f)]
    if missing:
        raise ConfigError(
            f"coupled tire parameters {type(p).__name__} lack {', '.join(missing)}; "
            f"accepted: an object with attributes {', '.join(_COUPLED_FIELDS)}"
        )
    if any(numeric(getattr(p, f), f"p.{f}") is None for f in _COUPLED_FIELDS):
        return  # symbolic parameters (a model's p vector): validated where their values are loaded
    check_range("p.k_0x", p.k_0x, lo=0.0, lo_open=True)
    check_range("p.k_0y", p.k_0y, lo=0.0, lo_open=True)
    check_range("p.a_1", p.a_1)
    check_range("p.a_2", p.a_2)
    # a_3 < 0 would drive lambda_gm = (a_3|lambda_s| + 1) lambda_gm0 to zero at
    # |lambda_s| = -1/a_3 and k_y to a division by zero.
    check_range("p.a_3", p.a_3, lo=0.0)
    check_range("p.alpha_x", p.alpha_x, lo=0.0, hi=1.0)
    check_range("p.alpha_y", p.alpha_y, lo=0.0, hi=1.0)
    check_range("p.lambda_max", p.lambda_max, lo=0.0, lo_open=True)
    check_range("p.x_max", p.x_max, lo=0.0, lo_open=True)
    check_range("p.lambda_sm0", p.lambda_sm0, lo=0.0, hi=float(p.lambda_max), lo_open=True, hi_open=True)
    check_range("p.lambda_gm0", p.lambda_gm0, lo=0.0, hi=LAMBDA_GM_CLIP * float(p.x_max),
           lo_open=True, hi_open=True)


def _coupled(ops: SimpleNamespace, ls: Any, lg: Any, p: Any, beta: Any) -> CoupledParameters:
    if beta is None:
        def absf(z: Any) -> Any:
            return ops.fabs(z)

        def pos(z: Any) -> Any:
            return ops.fmax(z, 0.0)

        def cap(z: Any, c: Any) -> Any:
            return ops.fmin(z, c)
    else:
        # Smooth |.|, max(., 0) and min(., c) so F_x, F_y are C-infinity in both
        # slips: otherwise |lambda_s| puts a kink in F_y at lambda_s = 0, the most
        # common operating point.  In the normal range (factors near 1, lambda_gm
        # far below the cap) the guards deviate by O(exp(-beta)/beta).
        def absf(z: Any) -> Any:
            return smooth_abs(ops, z, beta)

        def pos(z: Any) -> Any:
            return softplus(ops, z, beta)

        def cap(z: Any, c: Any) -> Any:
            return c - softplus(ops, c - z, beta)

    abs_s, abs_g = absf(ls), absf(lg)
    k_x = p.k_0x * pos(p.a_1 * abs_g + 1.0)
    lambda_sm = p.lambda_sm0 + 0.0 * ls
    widen = p.a_3 * abs_s + 1.0
    lambda_gm = cap(widen * p.lambda_gm0, LAMBDA_GM_CLIP * p.x_max)
    # k_y = k_0y (a_2|ls| + 1)/(a_3|ls| + 1); guarding the numerator keeps both
    # k_y and the lateral peak k_y lambda_gm = k_0y (a_2|ls| + 1) lambda_gm0 >= 0.
    k_y = p.k_0y * pos(p.a_2 * abs_s + 1.0) / widen
    return CoupledParameters(k_x, lambda_sm, k_y, lambda_gm)


def coupled_parameters(lambda_s: Any, lambda_gamma: Any, p: Any, *,
                       sharpness: Any = None) -> CoupledParameters:
    """Coupled law parameters of eqs. (2.61)-(2.62).

    k_x = k_0x max(a_1 |lambda_gamma| + 1, 0),  lambda_sm = lambda_sm0,
    k_y = k_0y max(a_2 |lambda_s| + 1, 0) / (a_3 |lambda_s| + 1),
    lambda_gm = min((a_3 |lambda_s| + 1) lambda_gm0, LAMBDA_GM_CLIP x_max).

    Parameters
    ----------
    lambda_s : float, array or CasADi expression
        Longitudinal slip ratio (2.22), dimensionless.
    lambda_gamma : float, array or CasADi expression
        Side slip ratio tan(gamma) (or lambda_eq), dimensionless.
    p : object
        Attributes k_0x, k_0y (N), a_1, a_2, a_3, lambda_sm0, lambda_max, alpha_x,
        lambda_gm0, x_max, alpha_y (dimensionless), e.g.
        ``singletrack.models.params.CoupledTireParams``.
    sharpness : float or CasADi expression, optional
        None (default): the exact |.|, max and min above.  A value beta > 0:
        |z| -> z tanh(beta z), max(u, 0) -> softplus_beta(u),
        min(u, c) -> c - softplus_beta(c - u), so the result is C-infinity.

    Returns
    -------
    CoupledParameters
        (k_x [N], lambda_sm [-], k_y [N], lambda_gm [-]), broadcast to the inputs.

    Notes
    -----
    Choices where the text is silent:

    * The text writes (2.61)-(2.62) for positive slips only; |lambda| makes F_x
      odd in lambda_s and even in lambda_gamma, F_y odd in lambda_gamma and
      even in lambda_s.
    * With a_1 = -5/3, a_1|lambda_gamma| + 1 reaches 0 at |lambda_gamma| = 0.6 and
      would turn the longitudinal stiffness negative; it is guarded at 0.
    * With a_2 = -2 the lateral peak k_y lambda_gm = k_0y (a_2|lambda_s| + 1)
      lambda_gm0 reaches 0 at |lambda_s| = 0.5 = lambda_max; the factor
      a_2|lambda_s| + 1 is guarded at 0, so k_y >= 0 and F_y = 0 beyond.
    * lambda_gm must stay below x_max for (2.28) to exist; it is clipped at
      LAMBDA_GM_CLIP x_max = 0.99 x_max (active for |lambda_s| >= 0.8 with the
      Sec. 2.6.1 constants, where F_y is already 0).
    """
    _validate_coupled(p)
    if sharpness is not None:
        validate_sharpness(sharpness)
    ops, (ls, lg, beta), scalar = prepare(lambda_s, lambda_gamma, 1.0 if sharpness is None else sharpness)
    out = _coupled(ops, ls, lg, p, None if sharpness is None else beta)
    if ops is NUMPY_OPS:
        out = CoupledParameters(*broadcast(*out))
    return CoupledParameters(*(finish(v, scalar) for v in out))


def coupled_forces(lambda_s: Any, lambda_gamma: Any, p: Any,
                   sharpness: Any = None) -> tuple[Any, Any]:
    """Coupled longitudinal and lateral forces (2.28) with (2.61)-(2.62).

    F_x = F(lambda_s; k_x, lambda_sm, lambda_max, alpha_x) and
    F_y = F(lambda_gamma; k_y, lambda_gm, x_max, alpha_y), the parameters from
    :func:`coupled_parameters`.

    Parameters
    ----------
    lambda_s, lambda_gamma, p
        As in :func:`coupled_parameters`.
    sharpness : float or CasADi expression, optional
        None: exact piecewise-linear laws and exact guards (the plant).  A value
        beta > 0: the smooth laws of :func:`smooth_piecewise_linear_force` and
        the smooth guards of :func:`coupled_parameters`, all with this beta.

    Returns
    -------
    F_x, F_y : same kind and broadcast shape as the inputs, N
        The text's laws (positive for positive slip); no vehicle signs.
    """
    _validate_coupled(p)
    if sharpness is not None:
        validate_sharpness(sharpness)
    ops, (ls, lg, beta), scalar = prepare(lambda_s, lambda_gamma, 1.0 if sharpness is None else sharpness)
    beta = None if sharpness is None else beta
    c = _coupled(ops, ls, lg, p, beta)
    f_x = piecewise_law(ops, ls, c.k_x, c.lambda_sm, p.lambda_max, p.alpha_x, beta)
    f_y = piecewise_law(ops, lg, c.k_y, c.lambda_gm, p.x_max, p.alpha_y, beta)
    if ops is NUMPY_OPS:
        f_x, f_y = broadcast(f_x, f_y)
    return finish(f_x, scalar), finish(f_y, scalar)
