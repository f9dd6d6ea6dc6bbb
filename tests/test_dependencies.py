"""Every third-party module the package imports is declared in pyproject.toml (issue 18); extras name themselves."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

from singletrack.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
#: folders that are not the installed package
SKIP_DIRS = {"tests", "bench", ".venv", "results", "docs"}


def _top_level_imports() -> dict[str, str]:
    found = {}
    for f in ROOT.rglob("*.py"):
        if SKIP_DIRS & set(f.relative_to(ROOT).parts):
            continue
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for n in names:
                found.setdefault(n.split(".")[0], str(f.relative_to(ROOT)))
    return found


def _declared() -> dict[str, set[str]]:
    proj = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    norm = lambda req: re.split(r"[<>=!~\[; ]", req, maxsplit=1)[0].lower().replace("_", "-")
    out = {"dependencies": {norm(r) for r in proj["dependencies"]}}
    for extra, reqs in proj.get("optional-dependencies", {}).items():
        out[extra] = {norm(r) for r in reqs}
    return out


def test_every_import_is_declared():
    dists = packages_distributions()
    declared = set().union(*_declared().values())
    missing = {}
    for mod, where in _top_level_imports().items():
        if mod in sys.stdlib_module_names or mod in ("singletrack", "__future__"):
            continue
        names = {d.lower().replace("_", "-") for d in dists.get(mod, [mod])}
        if not names & declared:
            missing[mod] = (where, sorted(names))
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"


def test_optional_modules_are_only_in_extras():
    dec = _declared()
    for mod in ("cvxpy", "clarabel"):
        assert mod not in dec["dependencies"] and mod in dec["convex"]


def test_missing_cvxpy_names_the_extra(monkeypatch):
    from singletrack.analysis.topp_report import build_problem
    from singletrack.ocp.topp import solve_topp

    problem, _ = build_problem("eight", "point-mass", None, 50)
    monkeypatch.setitem(sys.modules, "cvxpy", None)  # import cvxpy now raises ImportError, as on a base install
    with pytest.raises(ConfigError, match=r"TOPP method='socp' \(CLI: --method socp\) needs 'cvxpy'.*pip install 'singletrack\[convex\]'"):
        solve_topp(problem, "socp")
