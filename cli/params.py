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
    check_file(args.name)
    from singletrack.models.params import load_params

    p = load_params(args.name)
    print(f"{p.table()}  ({type(p).__name__})")
    for key in p.keys():
        value = getattr(p, key)
        print(f"  {key:16s} {value:<14.6g} {p.unit(key):8s} {p.source(key)}")
    return 0


def check_file(name: str) -> None:
    """A ``name`` that is an existing path must be a UTF-8 file (TOML is UTF-8): else `ConfigError` naming it."""
    from pathlib import Path

    from singletrack.errors import ConfigError

    path = Path(name)
    if not path.exists():
        return  # a set name, or a missing file: load_params says which
    if not path.is_file():
        raise ConfigError(f"NAME = {name!r} is a directory; accepted: a set name or a TOML file")
    data = path.read_bytes()
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"NAME = {name!r} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                          "accepted: a TOML file, which is UTF-8") from None
