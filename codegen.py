"""Compiled CasADi functions shared by every layer: cached C code generation, and structured RK4 sensitivities.

Two pieces, used by `singletrack.mpc.nmpc.shooting.MultipleShootingProblem` (issue 5, "RTI step time"):

* `rk4_sensitivities` builds one interval's RK4 map *with its Jacobians* by explicit forward
  sensitivity propagation: per RK4 stage ``K_i = f(x_i, u)``, ``dK_i = A(x_i, u) dx_i + B(x_i, u) du``
  with ``A = df/dx`` (n_x, n_x) and ``B = df/du`` (n_x, n_u) from one small SX function
  ``f_j(x, u) -> (f, A, B)`` (common subexpressions eliminated), chained in an MX graph.  The
  arithmetic is that of RK4 and its exact derivative (the variational equations of the discrete
  map), so it agrees with automatic differentiation of the expanded RK4 map to rounding; but the
  function body is one model evaluation called 4 n times instead of an unrolled graph, so its C code
  is ~120 kB (the expanded SX Jacobian of 4 RK4 substeps: 2.4-2.9 MB, 35-50 s of gcc) and it
  does about half the flops (the Jacobian of ``f`` is sparse, 34 of 88 entries on the motorcycle).
* `compile_function` generates C for a `casadi.Function` (``casadi.CodeGenerator``), compiles it
  with the machine's C compiler into a shared object cached under a key of the C source and the
  compiler command, and loads it with `casadi.external`.  Without a compiler, or when compiling or
  loading fails, it returns None and the caller keeps CasADi's virtual machine.

The cache directory is ``$SINGLETRACK_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/singletrack/codegen``
(``~/.cache/singletrack/codegen``); a shared object is written to a temporary name and renamed into
place, so concurrent processes never load a half-written file.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["rk4_sensitivities", "compile_function", "cache_dir", "CompileOptions"]

DEFAULT_FLAGS = ("-O1",)  # -O1 compiles the NMPC QP data in ~2 s; -O2/-O3 measured no faster at run time
DEFAULT_TIMEOUT_S = 600.0


@dataclass(frozen=True)
class CompileOptions:
    """How `compile_function` compiles: the compiler's optimization flags and its wall-time limit.

    Parameters
    ----------
    flags : tuple of str
        Optimization flags (``-fPIC -shared`` are added); part of the cache key.
    timeout_s : float
        Compiler wall-time limit, s; past it `compile_function` returns None (CasADi's VM).
    """

    flags: tuple[str, ...] = DEFAULT_FLAGS
    timeout_s: float = DEFAULT_TIMEOUT_S

    def __post_init__(self) -> None:
        from singletrack._validate import positive
        from singletrack.errors import ConfigError
        if not (isinstance(self.flags, tuple) and all(isinstance(f, str) and f.startswith("-") for f in self.flags)):
            raise ConfigError(f"CompileOptions.flags = {self.flags!r}; accepted: a tuple of compiler flags "
                              "such as ('-O1',)")
        positive("CompileOptions.timeout_s", self.timeout_s, unit="s")


def rk4_sensitivities(f: ca.Function, p, h: float, substeps: int, name: str = "rk4_sens") -> ca.Function:
    """One interval of RK4 with its Jacobians, ``(x, u) -> (x_next, dx_next/dx, dx_next/du)``.

    Parameters
    ----------
    f : casadi.Function
        ``f(x, u, p) -> xdot`` (SX-expandable), shapes (n_x,1), (n_u,1), (n_p,1) -> (n_x,1).
    p : array_like, shape (n_p,), or None
        Numeric model parameters (folded into the function); None: the parameters are a third input
        ``p`` (n_p,1) of the returned function (runtime values, no rebuild).
    h : float
        Interval length, s.
    substeps : int
        RK4 steps of ``h / substeps`` each (the scheme of `singletrack.ocp.transcription.build_interval`
        for multiple shooting with ``integrator="rk4"``).
    name : str

    Returns
    -------
    casadi.Function
        MX function ``(x, u) -> ...`` (``(x, u, p) -> ...`` with ``p=None``) with outputs of shapes
        (n_x,1), (n_x,n_x), (n_x,n_u).

    Notes
    -----
    The stages are written out rather than passed to `singletrack.models.core.rk4` on the stacked
    variational state ``[x | Sx | Su]``: that gives the same numbers to the bit, but the stacking and
    slicing copies (and ``A @ I`` in the first stage) made the compiled 40-stage map 15-18 % slower
    (measured interleaved, same process, gcc -O1).
    """
    nx, nu = f.size1_in(0), f.size1_in(1)
    xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    runtime = p is None  # the parameters as an input of the function instead of constants
    ps = ca.SX.sym("p", f.size1_in(2)) if runtime else ca.DM(np.asarray(p, dtype=float))
    fx = f(xs, us, ps)
    fj = ca.Function(f"{name}_fj", [xs, us, ps] if runtime else [xs, us],
                     [fx, ca.jacobian(fx, xs), ca.jacobian(fx, us)], {"cse": True})
    x, u = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
    pm = ca.MX.sym("p", f.size1_in(2)) if runtime else None
    extra = [pm] if runtime else []
    hs = h / substeps
    xk, Sx, Su = x, None, None  # Sx = dx_k/dx0 (identity at the start), Su = dx_k/du (zero)

    def deriv(xi, Sxi, Sui):
        k, A, B = fj(xi, u, *extra)
        if Sxi is None:
            return k, A, B
        return k, ca.mtimes(A, Sxi), ca.mtimes(A, Sui) + B

    for _ in range(int(substeps)):
        Sx0 = ca.MX.eye(nx) if Sx is None else Sx
        Su0 = ca.MX(nx, nu) if Su is None else Su
        k1, K1x, K1u = deriv(xk, Sx, Su)
        k2, K2x, K2u = deriv(xk + hs / 2 * k1, Sx0 + hs / 2 * K1x, Su0 + hs / 2 * K1u)
        k3, K3x, K3u = deriv(xk + hs / 2 * k2, Sx0 + hs / 2 * K2x, Su0 + hs / 2 * K2u)
        k4, K4x, K4u = deriv(xk + hs * k3, Sx0 + hs * K3x, Su0 + hs * K3u)
        xk = xk + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        Sx = Sx0 + hs / 6 * (K1x + 2 * K2x + 2 * K3x + K4x)
        Su = Su0 + hs / 6 * (K1u + 2 * K2u + 2 * K3u + K4u)
    return ca.Function(name, [x, u, *extra], [xk, Sx, Su], ["x", "u", *(["p"] if runtime else [])],
                       ["x_next", "A", "B"])


def cache_dir() -> Path:
    """The shared-object cache directory (created on first use)."""
    env = os.environ.get("SINGLETRACK_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "singletrack" / "codegen"


def _compiler() -> str | None:
    """``$CC`` if set (and found), else gcc or cc on the PATH; None if there is none."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc)
    return shutil.which("gcc") or shutil.which("cc")


def compile_function(fn: ca.Function, flags: tuple[str, ...] = DEFAULT_FLAGS, directory: Path | None = None,
                     timeout: float = DEFAULT_TIMEOUT_S, options: CompileOptions | None = None) -> ca.Function | None:
    """``fn`` as compiled C (`casadi.external`), or None where that is not possible.

    Parameters
    ----------
    fn : casadi.Function
    flags : tuple of str
        Optimization flags for the compiler (``-fPIC -shared`` are added).
    directory : pathlib.Path, optional
        Cache directory; default `cache_dir`.
    timeout : float
        Compiler time limit, s.
    options : CompileOptions, optional
        Flags and time limit together; when given, they replace ``flags`` and ``timeout``.

    Returns
    -------
    casadi.Function or None
        Same inputs and outputs as ``fn``; None (with a warning) if there is no C compiler or
        compiling or loading failed, so the caller can keep ``fn`` (CasADi's virtual machine).
    """
    if options is not None:
        if not isinstance(options, CompileOptions):
            from singletrack.errors import ConfigError
            raise ConfigError(f"compile_function.options = {options!r}; accepted: a CompileOptions or None")
        flags, timeout = options.flags, options.timeout_s
    cc = _compiler()
    if cc is None:
        warnings.warn("compile_function: no C compiler (gcc/cc) found; using CasADi's virtual machine",
                      RuntimeWarning, stacklevel=2)
        return None
    name = fn.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(fn)
    src = gen.dump()
    cmd = [cc, *flags, "-fPIC", "-shared"]
    key = hashlib.sha256("\0".join([src, " ".join(cmd), ca.__version__]).encode()).hexdigest()[:24]
    d = Path(directory) if directory is not None else cache_dir()
    so = d / f"{name}_{key}.so"
    try:
        if not so.exists():
            d.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=d) as tmp:
                c_file = Path(tmp) / f"{name}.c"
                c_file.write_text(src)
                out = Path(tmp) / "lib.so"
                res = subprocess.run([*cmd, str(c_file), "-o", str(out), "-lm"], capture_output=True, text=True,
                                     timeout=timeout)
                if res.returncode != 0:
                    warnings.warn(f"compile_function: {cc} failed on {name} ({res.stderr.strip()[:300]}); "
                                  "using CasADi's virtual machine", RuntimeWarning, stacklevel=2)
                    return None
                os.replace(out, so)  # atomic: a concurrent process sees the old state or the whole file
        return ca.external(name, str(so))
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        warnings.warn(f"compile_function: {name}: {exc}; using CasADi's virtual machine", RuntimeWarning,
                      stacklevel=2)
        return None
