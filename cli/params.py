"""``singletrack params``: print a parameter set with units and sources."""

from __future__ import annotations

NAME = "params"
HELP = "print a parameter set with units and sources"
DESCRIPTION = None


def add_arguments(parser):
    """The argument of ``singletrack params``; returns ``parser``."""
    parser.add_argument("name", help="motorcycle, coupled_tire, bikebot, psecr, beam_spring, rider_sensing, "
                                     "rider_bicycle")
    return parser


def run(args) -> int:
    """Print the table (`singletrack.models.params.load_params`); an unknown name raises (status 2)."""
    from singletrack.models.params import load_params

    p = load_params(args.name)
    print(f"{p.table()}  ({type(p).__name__})")
    for key in p.keys():
        value = getattr(p, key)
        print(f"  {key:16s} {value:<14.6g} {p.unit(key):8s} {p.source(key)}")
    return 0
