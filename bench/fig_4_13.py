"""Regenerate Figs 4.13 and 4.15-4.18 (contact) into bench/results/contact_figs.

Run: .venv/bin/python bench/fig_4_13.py
"""

from pathlib import Path

from singletrack.analysis.contact_report import write_contact_figures

if __name__ == "__main__":
    out = Path(__file__).resolve().parent / "results" / "contact_figs"
    write_contact_figures(out, fx=[44.5, 89.0, 133.5], fy=[44.5, 89.0, 133.5])
