"""Smoke test of the contact figures (singletrack contact)."""

from types import SimpleNamespace

from singletrack.analysis.io import load_json
from singletrack.cli.contact import run as contact_cli


def test_contact_cli_writes_figures(tmp_path):
    rc = contact_cli(SimpleNamespace(fx=[44.5, 133.5], fy=[89.0], out=tmp_path))
    assert rc == 0
    for name in ("fig_4_13_pressure", "fig_4_15_deformation", "fig_4_16_centre_line",
                 "fig_4_17_Pfy", "fig_4_18_single_peak", "fig_remark_4_2_tilt"):
        assert (tmp_path / f"{name}.png").stat().st_size > 1000
    s = load_json(tmp_path / "contact_summary.json")
    # stick zone shrinks with the load (Sec. 4.5.4)
    assert s["fx"]["44.5"]["n_stick"] > s["fx"]["133.5"]["n_stick"]
    # symmetric P_n: the last stick beams are centred; tilted toward the leading edge
    # (Remark 4.2) they move toward it, not toward the trailing edge of Sec. 4.5.4
    assert abs(s["tilt_170N"]["0.0"]["stick_centroid_x_over_Lx"]) < 1e-12  # grid symmetry, rounding
    assert s["tilt_170N"]["0.2"]["stick_centroid_x_over_Lx"] > 0.05
