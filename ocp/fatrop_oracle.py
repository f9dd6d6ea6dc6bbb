"""FATROP on the stage NLP with the per-stage exact derivatives: one compiled oracle library.

CasADi's ``fatrop`` plugin has no ``grad_f``/``jac_g``/``hess_lag`` options
(Ipopt's, which `singletrack.ocp.nlp_solve` uses to hand Ipopt the per-stage
derivatives of `singletrack.ocp.stage_derivatives`).  Without them FATROP
differentiates the mapped MX NLP itself: directional sweeps of the whole map
(on agile-eight at N = 50 one Hessian took 0.5 s that way, see
`singletrack.ocp.stage_derivatives`, against ~2.5 ms for the compiled
per-stage Hessians: ``bench/ocp_scale.py stages-c:50``, 10 iterations,
``hess_cpu_s`` 0.025 s).  What the plugin does honour is an *external* oracle:
when the NLP is a `casadi.external` Function, CasADi looks its derivative
functions up by name in the same shared library (``nlp_f``, ``nlp_g``,
``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``, with FATROP's signatures:
``nlp_grad_f(x, p) -> grad``, ``nlp_jac_g(x, p) -> (g, jac)``,
``nlp_hess_l(x, p, lam_f, lam_g) -> (grad of the Lagrangian, its full
symmetric Hessian)``).

`fatrop_oracle` writes that library: the MX assembly of
`stage_derivatives.derivative_expressions` (maps of the per-stage functions
and the constant scatter matrices) as C, linked against the per-stage
functions compiled once by `singletrack.codegen.compile_function` (each in a
cache folder of its own, keyed by its serialized graph, so the shared object
to link is known; they do not depend on N).  Only the small assembly is
compiled per mesh.  The library is cached under ``cache_dir() / "fatrop"``,
keyed by its C source and the linked objects.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from singletrack.codegen import cache_dir, compile_function
from singletrack.ocp.stage_derivatives import derivative_expressions

__all__ = ["fatrop_oracle", "ORACLE_FUNCTIONS"]

#: the functions of the library, in CasADi's names (the NLP itself first; ``nlp_grad`` is the base class's,
#: for the multipliers of the bounds)
ORACLE_FUNCTIONS = ("nlp", "nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_grad")
FLAGS = ("-O1",)
TIMEOUT_S = 900.0


def _key(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _linked(fn: ca.Function, objects: list[str]) -> ca.Function | None:
    """``fn`` compiled in a folder of its own (`compile_function`), its shared object appended to ``objects``."""
    d = cache_dir() / "linked" / _key(fn.serialize())
    ext = compile_function(fn, directory=d)
    if ext is None:
        return None
    found = sorted(d.glob(f"{fn.name()}_*.so"))
    if len(found) != 1:  # a compiler or flag change left two versions: recompile is cheap to avoid, refuse
        return None
    objects.append(str(found[0]))
    return ext


def oracle_functions(stage_pieces: dict, compiler=None) -> tuple[list[ca.Function], list[str]]:
    """The library's Functions (`ORACLE_FUNCTIONS`) and the shared objects they call.

    ``stage_pieces`` is `singletrack.ocp.stages.build_staged`'s ``"stage_pieces"``; ``compiler``
    (default: `_linked`, compiled and linked) may be False to keep the per-stage functions in SX.
    """
    objects: list[str] = []
    comp = (lambda fn: _linked(fn, objects)) if compiler is None else compiler
    e = derivative_expressions(stage_pieces["x"], stage_pieces["n_g"], stage_pieces["pieces"], comp,
                               stage_pieces["p"])
    x, p, lf, lg = e["x"], e["p"], e["lam_f"], e["lam_g"]
    hess = ca.triu2symm(e["hess"])
    grad_l = lf * e["grad"] + ca.mtimes(e["jac"].T, lg)
    xp = (["x", "p"])
    fns = [ca.Function("nlp", [x, p], [e["f"], e["g"]], xp, ["f", "g"]),
           ca.Function("nlp_f", [x, p], [e["f"]], xp, ["f"]),
           ca.Function("nlp_g", [x, p], [e["g"]], xp, ["g"]),
           ca.Function("nlp_grad_f", [x, p], [e["grad"]], xp, ["grad_f_x"]),
           ca.Function("nlp_jac_g", [x, p], [e["g"], e["jac"]], xp, ["g", "jac_g_x"]),
           ca.Function("nlp_hess_l", [x, p, lf, lg], [grad_l, hess], [*xp, "lam_f", "lam_g"],
                       ["grad_gamma_x", "hess_gamma_x_x"]),
           # the parameter gradient is not assembled (the pieces have no derivative in p): zero, with
           # calc_lam_p off (`singletrack.ocp.nlp_solve`), so no parametric sensitivity is reported from it
           ca.Function("nlp_grad", [x, p, lf, lg], [e["f"], e["g"], grad_l, ca.MX.zeros(p.sparsity())],
                       [*xp, "lam_f", "lam_g"], ["f", "g", "grad_gamma_x", "grad_gamma_p"])]
    return fns, sorted(set(objects))


def fatrop_oracle(stage_pieces: dict) -> ca.Function | None:
    """The NLP as an external Function whose library holds FATROP's derivative functions, or None.

    None (with a warning) when there is no C compiler or compiling fails; the caller then lets
    FATROP differentiate the MX NLP itself.
    """
    cc = shutil.which(os.environ.get("CC") or "gcc") or shutil.which("cc")
    if cc is None:
        warnings.warn("fatrop_oracle: no C compiler; FATROP differentiates the MX NLP", RuntimeWarning, stacklevel=2)
        return None
    fns, objects = oracle_functions(stage_pieces)
    gen = ca.CodeGenerator("fatrop_nlp.c", {"with_header": False})
    for fn in fns:
        gen.add(fn)
    src = gen.dump()
    cmd = [cc, *FLAGS, "-fPIC", "-shared"]
    d = cache_dir() / "fatrop"
    so = d / f"fatrop_nlp_{_key(chr(0).join([src, ' '.join(cmd), *objects, ca.__version__]))}.so"
    try:
        if not so.exists():
            d.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=d) as tmp:
                c_file, out = Path(tmp) / "fatrop_nlp.c", Path(tmp) / "lib.so"
                c_file.write_text(src)
                res = subprocess.run([*cmd, str(c_file), "-Wl,--no-as-needed", *objects, "-o", str(out), "-lm"],
                                     capture_output=True, text=True, timeout=TIMEOUT_S)
                if res.returncode != 0:
                    warnings.warn(f"fatrop_oracle: {cc} failed ({res.stderr.strip()[:300]})", RuntimeWarning,
                                  stacklevel=2)
                    return None
                os.replace(out, so)
        return ca.external("nlp", str(so))
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        warnings.warn(f"fatrop_oracle: {exc}", RuntimeWarning, stacklevel=2)
        return None
