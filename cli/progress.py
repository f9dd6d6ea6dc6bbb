"""A rich spinner and the elapsed time for the commands that run long without a progress bar of their own.

``simulate`` and ``closed-loop`` draw their own bar (`singletrack.mpc.simulate`); ``doa``
(~1 min), ``contact`` (~20 s), ``maneuver`` (~1 min) and ``estimate`` had nothing. The
spinner is drawn only on a terminal and not with ``-q``; rich is imported only then.
"""

from __future__ import annotations

import contextlib
import sys

__all__ = ["SPINNER_COMMANDS", "spinner"]

#: Commands that show the spinner.
SPINNER_COMMANDS = ("doa", "contact", "maneuver", "estimate", "compare")


def spinner(command: str, quiet: bool = False):
    """A context manager: the spinner ``singletrack COMMAND: running`` on stderr, or nothing."""
    if quiet or command not in SPINNER_COMMANDS or not sys.stderr.isatty():
        return contextlib.nullcontext()
    return _spinner(command)


@contextlib.contextmanager
def _spinner(command: str):
    from rich.console import Console
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    with Progress(SpinnerColumn(), TextColumn(f"singletrack {command}: running"), TimeElapsedColumn(),
                  console=Console(stderr=True), transient=True) as bar:
        bar.add_task(command, total=None)
        yield
