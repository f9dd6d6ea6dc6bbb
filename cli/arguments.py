"""The argparse parts every command shares: the parser class and argument types over `singletrack._validate`.

A type reports a bad value in the project's one format, ``--speed = -3.0 m/s;
accepted: finite > 0``, which argparse prints in one line after the option's
name; the parser exits with status 2 and no usage dump.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from singletrack import _validate
from singletrack.errors import ConfigError

__all__ = ["Parser", "positive", "nonnegative", "finite", "integer", "add_out"]


class Parser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line, exit status 2, no usage dump."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"singletrack: error: {message} (see --help)\n")


def _number_type(option: str, convert: Callable[[str], object], check: Callable[..., object],
                 **limits) -> Callable[[str], object]:
    """An argparse type: ``convert`` the text, then ``check(option, value, **limits)`` (a `_validate` check)."""

    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            value = text  # not a number: the check rejects it and names the text as given
        try:
            return check(option, value, **limits)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def _bounded(check: Callable[..., float], lower: float, closed_low: bool) -> Callable[..., float]:
    """``check`` when there is no ``maximum``, else `_validate.in_range` from ``lower`` to it."""

    def bounded(option, value, *, unit="", maximum=None):
        if maximum is None:
            return check(option, value, unit=unit)
        return _validate.in_range(option, value, lower, maximum, unit=unit, closed=(closed_low, True))

    return bounded


def positive(option: str, unit: str = "", maximum: float | None = None) -> Callable[[str], float]:
    """Type of an option taking a finite number > 0, at most ``maximum`` when given (``unit`` labels the message)."""
    return _number_type(option, float, _bounded(_validate.positive, 0.0, False), unit=unit, maximum=maximum)


def nonnegative(option: str, unit: str = "", maximum: float | None = None) -> Callable[[str], float]:
    """Type of an option taking a finite number >= 0, at most ``maximum`` when given."""
    return _number_type(option, float, _bounded(_validate.nonnegative, 0.0, True), unit=unit, maximum=maximum)


def finite(option: str, unit: str = "", bound: float | None = None) -> Callable[[str], float]:
    """Type of an option taking any finite number, of magnitude at most ``bound`` when given."""
    if bound is None:
        return _number_type(option, float, _validate.finite, unit=unit)
    return _number_type(option, float, _validate.in_range, lower=-bound, upper=bound, unit=unit)


def integer(option: str, minimum: int | None = None, maximum: int | None = None) -> Callable[[str], int]:
    """Type of an option taking an integer in ``[minimum, maximum]`` (each end when given)."""
    return _number_type(option, int, _validate.integer, minimum=minimum, maximum=maximum)


def add_out(parser: argparse.ArgumentParser, default: str | None, shown: str | None = None) -> None:
    """``--out DIR``, the output folder: ``default`` (None: chosen by the handler, described by ``shown``)."""
    parser.add_argument("--out", type=Path, default=None if default is None else Path(default), metavar="DIR",
                        help=f"output folder (default: {shown or default})")
