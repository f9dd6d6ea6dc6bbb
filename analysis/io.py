"""Atomic results I/O: NetCDF datasets and JSON, written through a temp file and renamed.

Every writer creates ``.<name>.<pid>-<random>.tmp`` in the destination's
directory, writes and ``fsync``s it, gives it the mode a plain ``open`` would
(``0666 & ~umask``: 0644 under the usual umask 022), then ``os.replace``s it onto
the destination. The rename is atomic on POSIX and Windows within one file
system, so a crash leaves either the old file or the new one, never a
half-written file; a sweep can treat "file exists" as "result complete". A
failed write removes its temp file; a killed one leaves it behind, and the next
write of the same destination removes it (its writer's process id no longer
runs).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from enum import Enum
from pathlib import Path
from typing import Any, Literal

import numpy as np
import xarray as xr

from singletrack._provenance import CONVENTIONS, provenance_attrs
from singletrack.errors import ConfigError

__all__ = ["atomic_path", "remove_stale_temps", "h5netcdf_available", "save_dataset", "load_dataset", "save_json",
           "load_json", "netcdf_safe", "to_jsonable", "with_provenance", "CONVENTIONS"]

_TMP_SUFFIX = ".tmp"
# Marks int64 variables narrowed to int32 for NetCDF-3 so that load_dataset restores the dtype.
_NC3_DTYPE_ATTR = "_singletrack_original_dtype"


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temp path next to ``path``; on success it replaces ``path`` atomically.

    Parameters
    ----------
    path : str or PathLike
        Destination. Its parent directory is created if missing.

    Yields
    ------
    pathlib.Path
        Temp file in the same directory, named ``.<name>.<random>.tmp``; a
        writer that infers the format from the suffix must be told the format.

    Notes
    -----
    If the body raises, the temp file is removed and the destination is left
    untouched.
    """
    dest = Path(path)
    if dest.name == "" or dest.is_dir():
        raise ConfigError(f"path = {str(path)!r} is a directory; accepted: a file path")
    dest.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(dest)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{dest.name}.{os.getpid()}-", suffix=_TMP_SUFFIX, dir=dest.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:  # flush file contents to disk before the rename makes them visible
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a result file follows the umask like open()
        os.replace(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(dest.parent)


def _umask() -> int:
    """The process umask, read without changing it where Linux allows (``/proc/self/status``)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # elsewhere: the set-and-restore idiom (not thread-safe, but brief)
    os.umask(mask)
    return mask


def _pid_running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # exists (another user's) or cannot tell: keep its file
    return True


#: a temp file without a writer id (the earlier ``.<name>.<random>.tmp`` form) is stale after this long, s
_LEGACY_STALE_S = 3600.0


def remove_stale_temps(path: str | os.PathLike) -> list[Path]:
    """Remove the temp files a killed writer of ``path`` left beside it.

    A temp file ``.<name>.<pid>-<random>.tmp`` is stale when process ``pid`` no
    longer runs on this machine; an older ``.<name>.<random>.tmp`` (no pid) when it
    is more than an hour old. Files of a running writer are kept, so two processes
    writing the same destination do not break each other.

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    dest = Path(path)
    removed = []
    prefix = f".{dest.name}."
    try:
        candidates = [c for c in dest.parent.iterdir() if c.name.startswith(prefix) and c.name.endswith(_TMP_SUFFIX)]
    except OSError:
        return removed
    now = time.time()
    for cand in candidates:
        middle = cand.name[len(prefix):-len(_TMP_SUFFIX)]
        pid_text, sep, _ = middle.partition("-")
        try:
            if sep and pid_text.isdigit():
                stale = int(pid_text) != os.getpid() and not _pid_running(int(pid_text))
            else:
                stale = now - cand.stat().st_mtime > _LEGACY_STALE_S
            if stale:
                cand.unlink()
                removed.append(cand)
        except OSError:
            continue  # vanished meanwhile, or not ours to remove
    return removed


def _fsync_dir(directory: Path) -> None:
    # Makes the rename itself durable; not supported on every platform/file system.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# --------------------------------------------------------------------------- attributes / JSON
def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` to plain JSON types.

    numpy scalars and arrays -> Python numbers and lists; dataclasses -> dicts;
    Enums -> their value; Paths -> str; sets/tuples -> lists; non-finite floats
    -> None (strict JSON has no NaN/inf). Mapping keys become str.

    Raises
    ------
    ConfigError
        For an object with no JSON representation (named with its type).
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        val = float(obj)
        return val if math.isfinite(val) else None
    if isinstance(obj, Enum):
        return to_jsonable(obj.value)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return [to_jsonable(v) for v in obj.tolist()] if obj.ndim else to_jsonable(obj.item())
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return sorted((to_jsonable(v) for v in obj), key=repr)
    if isinstance(obj, complex):
        raise ConfigError(f"to_jsonable: complex value {obj!r} has no JSON form; store real and imag parts")
    raise ConfigError(f"to_jsonable: object of type {type(obj).__name__} has no JSON form")


def _safe_attr(value: Any) -> Any:
    """One attribute value as a NetCDF-storable type (str, int, float, 1-D numeric array)."""
    if isinstance(value, (bool, np.bool_)):
        return json.dumps(bool(value))  # "true"/"false": NetCDF has no bool attribute type
    if isinstance(value, (str, int, float, np.integer, np.floating)):
        return value
    if isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype.kind in "iuf":
        return value
    if isinstance(value, (list, tuple)) and value and all(
        isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)) for v in value
    ):
        return np.asarray(value)
    return json.dumps(to_jsonable(value), sort_keys=True)


def netcdf_safe(ds: xr.Dataset) -> xr.Dataset:
    """Shallow copy of ``ds`` whose global, variable and coordinate attributes are NetCDF-storable.

    bools -> ``"true"``/``"false"``; dicts, None, nested or string lists,
    dataclasses -> JSON strings; numbers, strings and 1-D numeric arrays are
    kept. Data are not copied.
    """
    out = ds.copy(deep=False)
    out.attrs = {str(k): _safe_attr(v) for k, v in ds.attrs.items()}
    for name in list(out.variables):
        out[name].attrs = {str(k): _safe_attr(v) for k, v in ds[name].attrs.items()}
    return out


# --------------------------------------------------------------------------- datasets
def h5netcdf_available() -> bool:
    """True when h5netcdf can write, i.e. its h5py backend is importable."""
    try:
        import h5netcdf  # noqa: F401
        import h5py  # noqa: F401
    except ImportError:
        return False
    return True


def _resolve_engine(engine: str) -> str:
    if engine not in ("auto", "h5netcdf", "scipy"):
        raise ConfigError(f"engine = {engine!r}; accepted: 'auto', 'h5netcdf', 'scipy'")
    if engine == "auto":
        return "h5netcdf" if h5netcdf_available() else "scipy"
    if engine == "h5netcdf" and not h5netcdf_available():
        raise ConfigError("engine = 'h5netcdf' needs h5py, which is not installed; use engine='scipy' or install h5py")
    return engine


def save_dataset(
    ds: xr.Dataset, path: str | os.PathLike, *, engine: Literal["auto", "h5netcdf", "scipy"] = "auto"
) -> Path:
    """Write ``ds`` to NetCDF atomically.

    Parameters
    ----------
    ds : xarray.Dataset
        Written with the provenance attributes of `with_provenance` added
        (``Conventions``, ``history``, ``singletrack_version``, ``command_line``).
    path : str or PathLike
        Destination, conventionally ``*.nc``. Parent directories are created.
    engine : {"auto", "h5netcdf", "scipy"}
        ``"h5netcdf"`` writes NetCDF-4/HDF5 and needs h5py; ``"scipy"``
        writes NetCDF-3 (64-bit offset), which has no 64-bit integers:
        int64 variables are stored as int32 when their values fit, else
        `ConfigError`. ``"auto"`` takes h5netcdf when h5py is importable,
        else scipy. `load_dataset` reads either.

    Returns
    -------
    pathlib.Path
        The destination.
    """
    if not isinstance(ds, xr.Dataset):
        raise ConfigError(f"save_dataset: ds of type {type(ds).__name__}; accepted: xarray.Dataset")
    engine = _resolve_engine(engine)
    dest = Path(path)
    safe = netcdf_safe(with_provenance(ds))
    if engine == "scipy":
        safe = _netcdf3_safe(safe)
    with atomic_path(dest) as tmp:
        try:
            safe.to_netcdf(tmp, engine=engine)
        except OSError as exc:  # ENOSPC and friends: see release_failed_netcdf
            release_failed_netcdf(exc)
            raise
    return dest


def release_failed_netcdf(exc: BaseException) -> int:
    """Mark the h5netcdf files whose close raised ``exc`` as closed; returns how many.

    h5netcdf's ``File.close`` flushes, then closes the HDF5 file; when that close fails
    (ENOSPC) ``_closed`` stays False and ``File.__del__`` runs ``close`` again on the
    closed HDF5 handles: a segmentation fault when the traceback is dropped. The file is
    already unusable and its temporary file removed by `atomic_path`, so it is only marked.
    """
    h5netcdf = sys.modules.get("h5netcdf")
    if h5netcdf is None:
        return 0
    marked, seen, chain = 0, set(), [exc]
    while chain:
        e = chain.pop()
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        chain += [e.__context__, e.__cause__]
        tb = e.__traceback__
        while tb is not None:
            for value in list(tb.tb_frame.f_locals.values()):
                if isinstance(value, h5netcdf.File) and not value._closed:
                    value._closed = True
                    marked += 1
            tb = tb.tb_next
    return marked


def with_provenance(ds: xr.Dataset, argv: list[str] | None = None) -> xr.Dataset:
    """Shallow copy of ``ds`` with the global attributes every written file carries.

    ``Conventions`` (CF-1.10), ``history`` (``"<UTC ISO time>: <command line>"``,
    CF 2.6.2), ``singletrack_version`` and ``command_line`` (``sys.argv`` or
    ``argv``), from `singletrack._provenance.provenance_attrs`. Attributes ``ds``
    already has are kept, so a dataset stamped when it was built (the
    simulator's) is written unchanged and reads back identical.
    """
    out = ds.copy(deep=False)
    for key, value in provenance_attrs(argv).items():
        out.attrs.setdefault(key, value)
    return out


def _netcdf3_safe(ds: xr.Dataset) -> xr.Dataset:
    """NetCDF-3 has no int64: narrow to int32 (values checked), keeping the original dtype for decoding."""
    out = ds.copy(deep=False)
    for name in list(out.variables):
        var = out[name]
        if var.dtype == np.int64:
            info = np.iinfo(np.int32)
            vals = var.values
            if vals.size and (vals.min() < info.min or vals.max() > info.max):
                raise ConfigError(f"save_dataset(engine='scipy'): {name!r} has int64 values outside int32")
            narrowed = var.astype(np.int32)
            narrowed.attrs = {**var.attrs, _NC3_DTYPE_ATTR: "int64"}
            narrowed.encoding = {}
            out[name] = narrowed
    for key, val in list(out.attrs.items()):
        if isinstance(val, (int, np.integer)) and not isinstance(val, bool):
            out.attrs[key] = np.int32(val) if abs(int(val)) < 2**31 else float(val)
    return out


def load_dataset(path: str | os.PathLike) -> xr.Dataset:
    """Read a dataset written by `save_dataset` fully into memory and close the file.

    The engine follows the file's signature (HDF5 -> h5netcdf, NetCDF-3 ->
    scipy). Attributes stay as stored (JSON strings are not decoded).
    Time decoding is off: our ``time`` coordinate is plain seconds (``units="s"``).
    """
    src = Path(path)
    if not src.is_file():
        raise ConfigError(f"load_dataset: path = {str(path)!r} does not exist or is not a file")
    with open(src, "rb") as fh:
        magic = fh.read(8)
    if magic.startswith(b"\x89HDF"):
        engine = _resolve_engine("h5netcdf")
    elif magic.startswith(b"CDF"):
        engine = "scipy"
    else:
        raise ConfigError(f"load_dataset: {str(path)!r} is neither NetCDF-4/HDF5 nor NetCDF-3")
    with xr.open_dataset(src, engine=engine, decode_times=False, decode_timedelta=False) as ds:
        ds = ds.load()
    for name in list(ds.variables):
        if ds[name].attrs.get(_NC3_DTYPE_ATTR) == "int64":
            attrs = {k: v for k, v in ds[name].attrs.items() if k != _NC3_DTYPE_ATTR}
            restored = ds[name].astype(np.int64)
            restored.attrs = attrs
            ds[name] = restored
        elif ds[name].dtype == object and all(isinstance(v, str) for v in ds[name].values.ravel()):
            # NetCDF-4 variable-length strings come back as object arrays; restore numpy unicode.
            restored = ds[name].astype(str)
            restored.attrs = dict(ds[name].attrs)
            ds[name] = restored
    return ds


# --------------------------------------------------------------------------- JSON
def save_json(obj: Any, path: str | os.PathLike, *, indent: int = 2) -> Path:
    """Write ``obj`` as strict JSON atomically (see `to_jsonable` for the conversions).

    Returns
    -------
    pathlib.Path
        The destination.
    """
    text = json.dumps(to_jsonable(obj), indent=indent, sort_keys=False, allow_nan=False)
    dest = Path(path)
    with atomic_path(dest) as tmp:
        tmp.write_text(text + "\n", encoding="utf-8")
    return dest


def load_json(path: str | os.PathLike) -> Any:
    """Read a JSON file written by `save_json`."""
    src = Path(path)
    if not src.is_file():
        raise ConfigError(f"load_json: path = {str(path)!r} does not exist or is not a file")
    return json.loads(src.read_text(encoding="utf-8"))
