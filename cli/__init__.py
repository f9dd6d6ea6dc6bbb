"""Command-line interface: ``singletrack COMMAND ...`` (also ``python -m singletrack``).

Commands
--------
simulate     steer-step entry into a steady turn of the Ch.2 motorcycle (the demo)
closed-loop  the Ch.2 scenarios with the EIC and velocity-field controllers
compare      NMPC vs EIC vs velocity field on the eight scenarios, with a robustness set
maneuver     minimum-time maneuver OCPs (direct collocation)
topp         time-optimal speed profile along a path (reachability, SOCP, toppra)
contact      Ch.4 tire-road contact: stick-slip maps and stresses
doa          domains of attraction of the balance controllers (analytic, sampling, SOS, reachability)
estimate     Ch.5 rider-bicycle pose estimation (EKF vs strapdown) on synthetic rides
params       print a parameter set with units and sources
whipple      eigenvalues and critical speeds of the Meijaard 2007 benchmark bicycle

Every command that produces results takes ``--out DIR`` (default ``results/<command>``)
and writes its data as NetCDF, its figures as PNG and a ``summary.json``.
Bad arguments print one line and exit with status 2.

Each command is a module of this package with ``NAME``, ``HELP``, ``DESCRIPTION``,
``add_arguments(parser)`` and ``run(args) -> exit status``.  A module imports only
argparse and the standard library at the top; its ``run`` imports the numerical
modules, so ``singletrack --help`` and ``singletrack COMMAND --help`` load none of
them (casadi, numpy, scipy, xarray, matplotlib).
"""

from __future__ import annotations

import argparse
import sys

from singletrack.cli import (
    campaign,
    closed_loop,
    compare,
    contact,
    doa,
    estimate,
    maneuver,
    params,
    simulate,
    topp,
    whipple,
)
from singletrack.cli.arguments import Parser
from singletrack.errors import SingletrackError

__all__ = ["main", "build_parser", "COMMANDS"]

#: The command modules, in the order of ``singletrack --help``.
COMMANDS = (simulate, closed_loop, compare, campaign, maneuver, topp, contact, doa, estimate, params, whipple)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``singletrack`` command (each subcommand's handler in ``handler``)."""
    parser = Parser(prog="singletrack", description=__doc__.split("\n\n")[0],
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for command in COMMANDS:
        p = sub.add_parser(command.NAME, help=command.HELP, description=command.DESCRIPTION)
        command.add_arguments(p)
        p.set_defaults(handler=command.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``singletrack`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return args.handler(args)
    except SingletrackError as exc:
        print(f"singletrack {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0
