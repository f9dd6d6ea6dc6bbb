"""The global attributes every result file carries: conventions, history, version, command line.

A root module (like `singletrack.errors`) so that the Dataset builders of every
layer (`singletrack.mpc.simulation.recording`, `singletrack.ocp.result`) and the
writer (`singletrack.analysis.io.save_dataset`) share one definition.
"""

from __future__ import annotations

import datetime
import shlex
import sys

__all__ = ["CONVENTIONS", "provenance_attrs"]

#: the CF conventions version the files follow (units and long_name on every variable)
CONVENTIONS = "CF-1.10"


def provenance_attrs(argv: list[str] | None = None) -> dict[str, str]:
    """``Conventions``, ``history``, ``singletrack_version`` and ``command_line`` for now.

    Parameters
    ----------
    argv : list of str, optional
        The command line; default ``sys.argv``, joined with `shlex.join`.

    Returns
    -------
    dict
        ``history`` is ``"<UTC ISO 8601 time>: <command line>"`` (CF 2.6.2).
    """
    from singletrack import __version__

    cmd = shlex.join(sys.argv if argv is None else argv)
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    return {"Conventions": CONVENTIONS, "history": f"{stamp}: {cmd}", "singletrack_version": __version__,
            "command_line": cmd}
