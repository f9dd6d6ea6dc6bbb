"""The shipped Meijaard (2007) Table 1 file (issue 18: whipple no longer reads bicycleparameters' tests/)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from singletrack.models.whipple import BENCHMARK_FILE, PARAMETER_INFO, benchmark_parameters


def test_shipped_file_is_inside_the_package():
    import singletrack

    assert BENCHMARK_FILE.is_file()
    assert Path(singletrack.__file__).parent in BENCHMARK_FILE.parents
    assert "bicycleparameters" not in str(BENCHMARK_FILE.parent)


def test_values_equal_the_bicycleparameters_copy():
    # outside reference: the copy the values were taken from, when the installed bicycleparameters still has it
    yaml = pytest.importorskip("yaml")
    bp = pytest.importorskip("bicycleparameters")
    src = Path(bp.__file__).parent / "tests" / "parameter_sets" / "benchmark-benchmark.yml"
    if not src.is_file():
        pytest.skip(f"{src} not shipped by this bicycleparameters")
    ref = yaml.safe_load(src.read_text())["values"]
    got = benchmark_parameters()
    assert set(got) == set(PARAMETER_INFO)
    assert got == {k: float(ref[k]) for k in PARAMETER_INFO}  # exact: copied, not re-typed


def test_printed_table_1_values():
    # Meijaard et al. (2007) Table 1, as printed (lambda = pi/10)
    p = benchmark_parameters()
    assert p["lam"] == math.pi / 10
    assert (p["w"], p["c"], p["rR"], p["rF"], p["mB"], p["IHxz"]) == (1.02, 0.08, 0.3, 0.35, 85.0, -0.00756)
