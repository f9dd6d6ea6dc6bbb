"""``singletrack contact``: Ch.4 tire-road contact figures (Figs 4.13, 4.15-4.18)."""

from __future__ import annotations

from singletrack.cli import limits as lim
from singletrack.cli.arguments import add_out, finite

NAME = "contact"
HELP = "Ch.4 tire-road contact figures (Figs 4.13, 4.15-4.18)"
DESCRIPTION = ("Beam-spring stick-slip contact solved as a convex program; writes the deformation/stick-slip maps "
               "and centre-line stresses and contact_summary.json.")
#: `singletrack.analysis.contact_report.FORCES` and `BENDING_SIGNS` (copied: --help imports no numerics).
FORCES = (44.5, 89.0, 133.5)
BENDING_SIGNS = ("printed", "restoring")


def add_arguments(parser):
    """The options of ``singletrack contact``; returns ``parser``."""
    parser.add_argument("--fx", type=finite("--fx", "N", lim.MAX_FORCE), nargs="+", default=list(FORCES),
                        help=f"F_fx values, N, |F| at most {lim.MAX_FORCE:g}")
    parser.add_argument("--fy", type=finite("--fy", "N", lim.MAX_FORCE), nargs="+", default=list(FORCES),
                        help=f"F_fy values, N, |F| at most {lim.MAX_FORCE:g}")
    parser.add_argument("--bending-sign", dest="bending_sign", choices=BENDING_SIGNS, default="printed",
                        help="sign of the bending force (4.12): as printed, or restoring (docs/errata.md)")
    add_out(parser, "results/contact")
    return parser


def run(args) -> int:
    """Write the figures (`singletrack.analysis.contact_report.write_contact_figures`); exit status 0.

    ``args`` needs ``fx``, ``fy`` and ``out``; ``bending_sign`` defaults to "printed".
    """
    from singletrack.analysis.contact_report import write_contact_figures

    write_contact_figures(args.out, fx=args.fx, fy=args.fy, bending_sign=getattr(args, "bending_sign", "printed"))
    return 0
