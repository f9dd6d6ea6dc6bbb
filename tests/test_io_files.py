"""Result files (issue 18): mode follows the umask, a crash leaves no partial target, stale temps are removed."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure

from singletrack.analysis.io import atomic_path, remove_stale_temps, save_dataset, save_json
from singletrack.analysis.plots import save_figure


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def _writers(tmp_path):
    fig = Figure()
    fig.subplots().plot([0, 1], [0, 1])
    ds = xr.Dataset({"v": ("t", np.arange(3.0), {"units": "m/s"})})
    return {
        "json": lambda: save_json({"a": 1}, tmp_path / "r.json"),
        "netcdf": lambda: save_dataset(ds, tmp_path / "r.nc"),
        "figure": lambda: save_figure(fig, tmp_path / "r.png"),
    }


@pytest.fixture
def umask():
    old = os.umask(0o022)
    yield lambda m: os.umask(m)
    os.umask(old)


@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
@pytest.mark.parametrize("kind", ["json", "netcdf", "figure"])
def test_mode_follows_umask(tmp_path, umask, mask, expected, kind):
    umask(mask)
    dest = _writers(tmp_path)[kind]()
    assert _mode(dest) == expected
    # the same mode a plain open() gives under this umask (the outside reference)
    ref = tmp_path / "plain"
    ref.write_text("x")
    assert _mode(ref) == expected


_CRASH = textwrap.dedent("""
    import os, sys
    from singletrack.analysis.io import atomic_path
    with atomic_path(sys.argv[1]) as tmp:
        tmp.write_bytes(b"partial")
        os._exit(9)  # killed between write and rename: no finally block, no cleanup
""")


def test_crash_between_write_and_rename_leaves_no_partial_target(tmp_path):
    dest = tmp_path / "result.json"
    rc = subprocess.run([sys.executable, "-c", _CRASH, str(dest)]).returncode
    assert rc == 9
    assert not dest.exists()
    stale = [p for p in tmp_path.iterdir() if p.name.startswith(".result.json.")]
    assert len(stale) == 1 and stale[0].read_bytes() == b"partial"  # recognizably a temp file
    # the previous content survives a crash too
    save_json({"ok": 1}, dest)
    rc = subprocess.run([sys.executable, "-c", _CRASH, str(dest)]).returncode
    assert rc == 9 and dest.read_text() == '{\n  "ok": 1\n}\n'


def test_next_write_removes_stale_temps(tmp_path):
    dest = tmp_path / "result.json"
    subprocess.run([sys.executable, "-c", _CRASH, str(dest)])
    assert [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    save_json({"ok": 1}, dest)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


def test_live_writer_temp_is_kept(tmp_path):
    dest = tmp_path / "r.json"
    live = tmp_path / f".r.json.{os.getppid()}-abc.tmp"  # the parent process (pytest's runner) is alive
    live.write_text("in progress")
    other = tmp_path / ".other.json.1-abc.tmp"  # another destination's temp is not touched
    other.write_text("x")
    save_json({}, dest)
    assert live.exists() and other.exists()


def test_legacy_temp_removed_only_when_old(tmp_path):
    dest = tmp_path / "r.json"
    fresh, old = tmp_path / ".r.json.k3j2.tmp", tmp_path / ".r.json.zz91.tmp"
    fresh.write_text("x")
    old.write_text("x")
    t = time.time() - 7200.0
    os.utime(old, (t, t))
    assert remove_stale_temps(dest) == [old]
    assert fresh.exists() and not old.exists()


def test_failed_body_removes_temp_and_keeps_target(tmp_path):
    dest = tmp_path / "r.txt"
    dest.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(dest) as tmp:
        tmp.write_text("new")
        raise RuntimeError("boom")
    assert dest.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.txt"]
