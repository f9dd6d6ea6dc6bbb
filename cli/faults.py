"""Filesystem faults of the CLI: ``--out`` checked before any work, an `OSError` described in one line.

Only the standard library is imported here (``--help`` stays fast).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from singletrack.errors import ConfigError

__all__ = ["check_out", "os_error_line", "MIN_FREE_BYTES"]

#: Free space ``--out`` must have before a command starts: the smallest result set (whipple:
#: one PNG and a JSON) is ~0.1 MiB, a TOPP or simulation run writes 0.5-5 MiB.
MIN_FREE_BYTES = 1 << 20


def check_out(out: str | os.PathLike, option: str = "--out") -> Path:
    """Check that ``out`` is, or can be made, a writable directory with room; create nothing.

    Raises
    ------
    ConfigError
        ``out`` is a file, lies under a file, is not writable, or its file system has less
        than `MIN_FREE_BYTES` free. The message names ``option`` and the path.
    """
    import shutil  # here, not at the top: tempfile and shutil cost ~10 ms of --help
    import tempfile

    path = Path(out)
    label = f"{option} = {str(out)!r}"
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{label} exists and is not a directory; accepted: a directory (existing or new)")
    base = path
    while not base.exists():  # the nearest existing ancestor, where the folder would be made
        if base.parent == base:
            break
        base = base.parent
    if base.exists() and not base.is_dir():
        raise ConfigError(f"{label}: {str(base)!r} is not a directory; accepted: a directory (existing or new)")
    try:  # a real probe: os.access says yes to root on a read-only mount or a chmod'ed folder
        with tempfile.TemporaryFile(dir=base, prefix=".singletrack-probe."):
            pass
    except OSError as exc:
        raise ConfigError(f"{label}: cannot write in {str(base)!r}: {_reason(exc)}; "
                          f"accepted: a writable directory") from None
    free = shutil.disk_usage(base).free
    if free < MIN_FREE_BYTES:
        raise ConfigError(f"{label}: {free} bytes free on its file system; accepted: at least {MIN_FREE_BYTES}")
    return path


def _reason(exc: OSError) -> str:
    if exc.errno is not None:
        name = errno.errorcode.get(exc.errno, str(exc.errno))
        return f"{os.strerror(exc.errno)} ({name})"
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def os_error_line(exc: OSError, out: object = None) -> str:
    """One line describing ``exc`` (h5py's messages span lines: only errno's text is kept)."""
    where = exc.filename if getattr(exc, "filename", None) else None
    head = f"--out = {str(out)!r}: " if out is not None else ""
    return f"{head}{'' if where is None else f'{where}: '}{_reason(exc)}"
