"""Bad inputs and filesystem faults of the CLI: one line on stderr, the option named, the right status, no file left.

The matrix of issue 18, run in-process (``singletrack.cli.main`` with capsys) so that it
stays fast: nearly every case is refused by argparse or by the command's own checks
before any numerical module is imported. The groups follow the issue:

- ``out``: faults of the output folder (a file, under a file, not writable, no space);
- ``huge``: finite values above an option's upper bound (memory or model validity);
- ``params``: parameter files that are directories, not UTF-8, missing or not TOML;
- ``unchecked``: values that were accepted before, and options ignored in combination;
- ``nonfinite``: nan, inf and text on every numeric option;
- ``tireset``: unknown ``--tire-set`` names and the combinations it cannot serve;
- ``pathfile``: ``--path-file`` CSVs that are missing, empty, too short, duplicated, cusped or not numbers
  (topp and maneuver), and the combinations each command cannot serve (maneuver: an open path,
  a maneuver name, ``--guess nmpc``, ``--baseline``).

Faults the test process cannot cause for real are emulated, and the case's id says so:
``os.access`` and file modes do not stop root, so "read-only" and "permission" make the
write probe raise EROFS/EACCES; "no space" at write time makes the writer raise ENOSPC.
One case fills a real 64 KiB tmpfs in a subprocess (root only: it needs ``mount``).
"""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from singletrack.cli import main

# Commands with --out, with the arguments they need to run at all.
OUT_COMMANDS = {
    "simulate": ["simulate"],
    "closed-loop": ["closed-loop", "--scenario", "general"],
    "compare": ["compare"],
    "maneuver": ["maneuver", "lane-change"],
    "topp": ["topp"],
    "contact": ["contact"],
    "doa": ["doa", "--system", "van-der-pol"],
    "estimate": ["estimate"],
    "whipple": ["whipple"],
}


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")} if folder.exists() else set()


def _run(argv, capsys):
    """Exit status and stderr of ``singletrack argv`` (argparse's SystemExit is a status too)."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.err


def _check(code, err, status, fragments):
    assert code == status, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


# ---------------------------------------------------------------- huge, unchecked, nonfinite: argparse or run checks
#: (argv, fragments the message names). Each case fails with status 2 before any work.
BAD_VALUES = {
    # huge: finite values above the upper bound (the cases first)
    "huge/simulate-t-final-1e9": (["simulate", "--t-final", "1e9"], ["--t-final", "3600"]),
    "huge/simulate-steps": (["simulate", "--t-final", "3000", "--dt", "0.001"], ["--t-final", "--dt", "steps"]),
    "huge/topp-grid": (["topp", "--grid", "99999999999"], ["--grid", "100000"]),
    "huge/topp-start-speed": (["topp", "--start-speed", "1e300", "--grid", "50"], ["--start-speed", "80"]),
    "huge/topp-end-speed": (["topp", "--end-speed", "1e3"], ["--end-speed"]),
    "huge/whipple-v-max": (["whipple", "--v-max", "1e15"], ["--v-max", "100"]),
    "huge/simulate-speed": (["simulate", "--speed", "1e6"], ["--speed", "80"]),
    "huge/closed-loop-v0": (["closed-loop", "--scenario", "general", "--v0", "1e4"], ["--v0", "80"]),
    "huge/topp-mu": (["topp", "--mu", "1e300"], ["--mu", "3"]),
    "huge/topp-polygon": (["topp", "--polygon-sides", "100000"], ["--polygon-sides"]),
    "huge/simulate-dt": (["simulate", "--dt", "5"], ["--dt"]),
    "huge/simulate-control-period": (["simulate", "--control-period", "50"], ["--control-period"]),
    "huge/simulate-ramp": (["simulate", "--ramp", "1e7"], ["--ramp"]),
    "huge/simulate-t-step": (["simulate", "--t-step", "1e7"], ["--t-step"]),
    "huge/simulate-seed": (["simulate", "--seed", str(2**40)], ["--seed"]),
    "huge/closed-loop-t-final": (["closed-loop", "--scenario", "general", "--t-final", "1e9"], ["--t-final"]),
    "huge/closed-loop-seed": (["closed-loop", "--scenario", "general", "--seed", str(2**33)], ["--seed"]),
    "huge/compare-t-final": (["compare", "--t-final", "1e9"], ["--t-final"]),
    "huge/compare-robustness-t-final": (["compare", "--robustness-t-final", "1e9"], ["--robustness-t-final"]),
    "huge/compare-max-run-wall": (["compare", "--max-run-wall", "1e12"], ["--max-run-wall"]),
    "huge/compare-seed": (["compare", "--seed", str(2**33)], ["--seed"]),
    "huge/maneuver-N": (["maneuver", "lane-change", "-N", "10000000"], ["-N"]),
    "huge/maneuver-degree": (["maneuver", "lane-change", "--degree", "50"], ["--degree"]),
    "huge/maneuver-corridor": (["maneuver", "lane-change", "--corridor", "1e9"], ["--corridor"]),
    "huge/maneuver-max-iter": (["maneuver", "lane-change", "--max-iter", "10000000000"], ["--max-iter"]),
    "huge/maneuver-slip": (["maneuver", "lane-change", "--guess", "nmpc", "--nmpc-slip-max", "2"],
                           ["--nmpc-slip-max"]),
    "huge/doa-K": (["doa", "--system", "van-der-pol", "--K", "1e9"], ["--K"]),
    "huge/doa-lam": (["doa", "--system", "van-der-pol", "--lam", "1e9"], ["--lam"]),
    "huge/contact-fx": (["contact", "--fx", "1e9"], ["--fx"]),
    "huge/contact-fy": (["contact", "--fy=-1e9"], ["--fy"]),
    "huge/estimate-seed": (["estimate", "--seed", str(2**33)], ["--seed"]),
    # unchecked before: negative and zero values, options ignored in combination
    "unchecked/maneuver-max-iter-negative": (["maneuver", "lane-change", "--max-iter=-5"], ["--max-iter"]),
    "unchecked/maneuver-slip-negative": (["maneuver", "lane-change", "--nmpc-slip-max=-3"], ["--nmpc-slip-max"]),
    "unchecked/closed-loop-v0-negative": (["closed-loop", "--scenario", "general", "--v0=-5"], ["--v0"]),
    "unchecked/maneuver-N-3": (["maneuver", "lane-change", "-N", "3"], ["-N"]),
    "unchecked/maneuver-degree-0": (["maneuver", "lane-change", "--degree", "0"], ["--degree"]),
    "unchecked/topp-grid-0": (["topp", "--grid", "0"], ["--grid"]),
    "unchecked/topp-grid-negative": (["topp", "--grid=-10"], ["--grid"]),
    "unchecked/topp-polygon-3": (["topp", "--polygon-sides", "3"], ["--polygon-sides"]),
    "unchecked/topp-start-speed-negative": (["topp", "--start-speed=-1"], ["--start-speed"]),
    "unchecked/simulate-t-step-negative": (["simulate", "--t-step=-1"], ["--t-step"]),
    "unchecked/simulate-t-step-after-end": (["simulate", "--t-step", "20", "--t-final", "10"],
                                            ["--t-step", "--t-final"]),
    "unchecked/simulate-control-period-long": (["simulate", "--t-final", "0.5", "--t-step", "0", "--control-period", "1", "--dt",
                                                "0.1"], ["--control-period", "--t-final"]),
    "unchecked/simulate-seed-negative": (["simulate", "--seed=-1"], ["--seed"]),
    "unchecked/closed-loop-eic-augmented": (["closed-loop", "--scenario", "general", "--controller", "eic",
                                             "--variant", "augmented"], ["--variant", "--controller"]),
    "unchecked/closed-loop-default-eic-augmented": (["closed-loop", "--scenario", "eight-tracking", "--variant",
                                                     "augmented"], ["--variant", "--controller"]),
    "unchecked/compare-no-robustness-t-final": (["compare", "--no-robustness", "--robustness-t-final", "5"],
                                                ["--no-robustness", "--robustness-t-final"]),
    "unchecked/topp-periodic-start": (["topp", "--periodic", "--start-speed", "3"], ["--periodic", "--start-speed"]),
    "unchecked/topp-periodic-end": (["topp", "--periodic", "--end-speed", "0"], ["--periodic", "--end-speed"]),
    "unchecked/maneuver-slip-without-nmpc": (["maneuver", "lane-change", "--nmpc-slip-max", "0.05"],
                                             ["--nmpc-slip-max", "--guess"]),
    "unchecked/maneuver-noise-without-nmpc": (["maneuver", "lane-change", "--guess-noise", "none"],
                                              ["--guess-noise", "--guess"]),
    "unchecked/doa-K-zero": (["doa", "--system", "van-der-pol", "--K", "0"], ["--K"]),
    "unchecked/whipple-v-max-zero": (["whipple", "--v-max", "0"], ["--v-max"]),
    "unchecked/topp-mu-zero": (["topp", "--mu", "0"], ["--mu"]),
    "unchecked/compare-t-final-zero": (["compare", "--t-final", "0"], ["--t-final"]),
    "unchecked/maneuver-lane-change-corridor": (["maneuver", "lane-change", "--corridor", "2"],
                                                ["--corridor", "lane-change"]),
    "unchecked/maneuver-lane-change-formulation": (["maneuver", "lane-change", "--formulation", "time"],
                                                   ["--formulation", "lane-change"]),
    "unchecked/maneuver-lane-change-guess-topp": (["maneuver", "lane-change", "--guess", "topp"],
                                                  ["--guess", "lane-change"]),
    "unchecked/maneuver-degree-not-radau": (["maneuver", "agile-eight-laptime", "--transcription", "hermite-simpson",
                                             "--degree", "4"], ["--degree", "--transcription"]),
    # tireset: the tire set of topp, maneuver and compare
    "tireset/topp-unknown": (["topp", "--model", "motorcycle", "--tire-set", "slick"], ["--tire-set", "slick"]),
    "tireset/topp-empty": (["topp", "--model", "motorcycle", "--tire-set="], ["--tire-set"]),
    "tireset/topp-case": (["topp", "--model", "motorcycle", "--tire-set", "Road"], ["--tire-set", "Road"]),
    "tireset/topp-point-mass": (["topp", "--tire-set", "road"], ["--tire-set", "--model"]),
    "tireset/topp-point-mass-default-set": (["topp", "--model", "point-mass", "--tire-set", "table-2-1"],
                                            ["--tire-set", "--model"]),
    "tireset/maneuver-unknown": (["maneuver", "lane-change", "--tire-set", "slick"], ["--tire-set", "slick"]),
    "tireset/maneuver-road-guess-nmpc": (["maneuver", "agile-eight-laptime", "--tire-set", "road", "--guess",
                                          "nmpc"], ["--tire-set", "--guess"]),
    "tireset/maneuver-road-baseline": (["maneuver", "lane-change", "--tire-set", "road", "--baseline"],
                                       ["--tire-set", "--baseline"]),
    "tireset/compare-unknown": (["compare", "--tire-set", "slick"], ["--tire-set", "slick"]),
    "tireset/compare-number": (["compare", "--tire-set", "1.2"], ["--tire-set", "1.2"]),
    # pathfile: maneuver needs a name or a path file
    "pathfile/maneuver-neither": (["maneuver"], ["no maneuver", "--path-file"]),
}

#: Every numeric option, with the arguments its command needs (nonfinite group: nan, inf, -inf, text).
NUMERIC_OPTIONS = [
    (["simulate"], "--speed"), (["simulate"], "--t-final"), (["simulate"], "--steer-step"),
    (["simulate"], "--dt"), (["simulate"], "--ramp"), (["simulate"], "--t-step"),
    (["simulate"], "--control-period"), (["closed-loop", "--scenario", "general"], "--v0"),
    (["closed-loop", "--scenario", "general"], "--beta2"), (["closed-loop", "--scenario", "general"], "--t-final"),
    (["compare"], "--t-final"), (["compare"], "--max-run-wall"), (["topp"], "--mu"), (["topp"], "--start-speed"),
    (["topp"], "--grid"), (["maneuver", "lane-change"], "--corridor"), (["maneuver", "lane-change"], "--max-iter"),
    (["doa", "--system", "van-der-pol"], "--K"), (["contact"], "--fx"), (["whipple"], "--v-max"),
]
for _cmd, _option in NUMERIC_OPTIONS:
    for _value in ("nan", "inf", "-inf", "abc"):
        BAD_VALUES[f"nonfinite/{_cmd[0]}{_option}-{_value}"] = ([*_cmd, f"{_option}={_value}"], [_option])


@pytest.mark.parametrize("case", sorted(BAD_VALUES))
def test_bad_value_one_line_status_2(case, tmp_path, capsys):
    argv, fragments = BAD_VALUES[case]
    out = tmp_path / "out"
    code, err = _run([*argv, "--out", str(out)], capsys)
    _check(code, err, 2, fragments)
    assert _files(out) == set(), "a refused run leaves no file"


def test_steer_step_without_steady_turn_names_both(tmp_path, capsys):
    """``simulate --speed 40``: the steady-turn family has no member at 40 m/s and sigma 0.05 (Newton fails)."""
    out = tmp_path / "out"
    code, err = _run(["simulate", "--speed", "40", "--out", str(out)], capsys)
    _check(code, err, 2, ["--speed", "--steer-step"])
    assert _files(out) == set()


# ---------------------------------------------------------------------------------------------- params group
def _param_case(kind: str, tmp_path: Path) -> Path:
    if kind == "directory":
        path = tmp_path / "DIR.toml"
        path.mkdir()
    elif kind == "latin-1":
        path = tmp_path / "latin1.toml"
        path.write_bytes('[meta]\ntable = "caf\xe9"\n'.encode("latin-1"))
    elif kind == "missing":
        path = tmp_path / "missing.toml"
    elif kind == "not-toml":
        path = tmp_path / "bad.toml"
        path.write_text("this is = = not toml\n")
    else:  # empty file: no [meta] table naming the set
        path = tmp_path / "empty.toml"
        path.write_text("")
    return path


@pytest.mark.parametrize("kind", ["directory", "latin-1", "missing", "not-toml", "empty"])
def test_parameter_file_faults(kind, tmp_path, capsys):
    path = _param_case(kind, tmp_path)
    before = _files(tmp_path)
    code, err = _run(["params", str(path)], capsys)
    _check(code, err, 2, [path.name])
    assert _files(tmp_path) == before


# ---------------------------------------------------------------------------------------------- pathfile group
_GOOD_ROWS = "0,0\n10,0\n20,5\n20,15\n10,20\n0,15\n"
#: kind -> (file text, or None for no file / a directory, extra arguments, fragments of the message)
PATH_FILES = {
    "missing": (None, [], ["--path-file", "does not exist"]),
    "directory": ("<dir>", [], ["--path-file", "is a directory"]),
    "empty": ("", [], ["--path-file", "no waypoints"]),
    "header-only": ("x,y\n", [], ["--path-file", "no waypoints"]),
    "too-few": ("0,0\n1,0\n2,1\n", [], ["--path-file", "3 distinct waypoints", "at least 6"]),
    "duplicate": ("0,0\n1,0\n1,0\n2,1\n3,1\n4,2\n5,2\n", [], ["--path-file", "row 3", "repeats row 2"]),
    "cusp": ("0,0\n1,0\n2,0\n1.5,0.01\n3,1\n4,2\n5,2\n", [], ["--path-file", "row 3", "cusp"]),
    "non-numeric": ("0,0\n1,0\nabc,1\n3,1\n4,2\n5,2\n", [], ["--path-file", "row 3", "'abc'"]),
    "nan": ("0,0\n1,0\n2,nan\n3,1\n4,2\n5,2\n", [], ["--path-file", "row 3", "'nan'"]),
    "inf": ("0,0\n1,0\n2,1e999\n3,1\n4,2\n5,2\n", [], ["--path-file", "row 3", "1e999"]),
    "three-columns": ("0,0,0\n", [], ["--path-file", "row 1", "3 fields"]),
    "latin-1": ("<latin-1>", [], ["--path-file", "not UTF-8"]),
    "with-path": (_GOOD_ROWS, ["--path", "eight"], ["--path-file", "--path"]),
    "periodic-open": (_GOOD_ROWS, ["--periodic"], ["--path-file", "--periodic"]),
}


_CLOSED_ROWS = _GOOD_ROWS + "0,0\n"
#: maneuver: every file fault above (the argument-free ones) plus its own combinations
MANEUVER_PATH_FILES = {
    **{kind: case for kind, case in PATH_FILES.items() if not case[1]},
    "cusp-at-closure": ("0,0\n10,0\n20,0\n30,0\n20,0.1\n10,0.1\n0,0\n", [], ["--path-file", "row 1", "cusp"]),
    "open": (_GOOD_ROWS, [], ["--path-file", "open path", "last row"]),
    "with-name": (_CLOSED_ROWS, ["agile-eight-laptime"], ["--path-file", "agile-eight-laptime", "one curve"]),
    "guess-nmpc": (_CLOSED_ROWS, ["--guess", "nmpc"], ["--path-file", "--guess nmpc"]),
    "baseline": (_CLOSED_ROWS, ["--baseline"], ["--path-file", "--baseline"]),
}


def _path_file_case(command, cases, kind, tmp_path, capsys):
    text, extra, fragments = cases[kind]
    src = tmp_path / "src"
    src.mkdir()
    path = src / "waypoints.csv"
    if text == "<dir>":
        path.mkdir()
    elif text == "<latin-1>":
        path.write_bytes("x,y\n0,0\ncaf\xe9,1\n".encode("latin-1"))
    elif text is not None:
        path.write_text(text)
    before = _files(src)
    out = tmp_path / "out"
    names = [a for a in extra if command == "maneuver" and a.endswith("laptime")]  # a positional maneuver name
    rest = [a for a in extra if a not in names]
    code, err = _run([command, *names, "--path-file", str(path), *rest, "--out", str(out)], capsys)
    _check(code, err, 2, [*fragments, "waypoints.csv"])
    assert _files(out) == set() and _files(src) == before, "a refused run leaves no file"


@pytest.mark.parametrize("kind", sorted(PATH_FILES))
def test_path_file_faults(kind, tmp_path, capsys):
    _path_file_case("topp", PATH_FILES, kind, tmp_path, capsys)


@pytest.mark.parametrize("kind", sorted(MANEUVER_PATH_FILES))
def test_maneuver_path_file_faults(kind, tmp_path, capsys):
    _path_file_case("maneuver", MANEUVER_PATH_FILES, kind, tmp_path, capsys)


# ---------------------------------------------------------------------------------------------- out group
@pytest.mark.parametrize("command", sorted(OUT_COMMANDS))
def test_out_is_a_file(command, tmp_path, capsys):
    out = tmp_path / "f"
    out.write_text("keep")
    code, err = _run([*OUT_COMMANDS[command], "--out", str(out)], capsys)
    _check(code, err, 1, ["--out", "not a directory"])
    assert out.read_text() == "keep" and _files(tmp_path) == {"f"}


@pytest.mark.parametrize("command", sorted(OUT_COMMANDS))
def test_out_under_a_file(command, tmp_path, capsys):
    (tmp_path / "f").write_text("keep")
    code, err = _run([*OUT_COMMANDS[command], "--out", str(tmp_path / "f" / "out")], capsys)
    _check(code, err, 1, ["--out", "not a directory"])
    assert _files(tmp_path) == {"f"}


@pytest.mark.parametrize("command", ["whipple", "topp", "closed-loop"])
def test_out_in_proc(command, capsys):
    """``/proc/x/out``: /proc takes no new entries (ENOENT or EACCES, depending on the kernel)."""
    code, err = _run([*OUT_COMMANDS[command], "--out", "/proc/x/out"], capsys)
    _check(code, err, 1, ["--out", "/proc"])
    assert not Path("/proc/x").exists()


@pytest.mark.parametrize("fault", [errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT])
@pytest.mark.parametrize("command", ["whipple", "topp", "simulate"])
def test_out_not_writable_emulated(command, fault, tmp_path, capsys, monkeypatch):
    """Read-only / permission / quota, emulated: the write probe raises (root ignores modes)."""
    def refuse(*args, **kwargs):
        raise OSError(fault, os.strerror(fault))

    monkeypatch.setattr("tempfile.TemporaryFile", refuse)
    out = tmp_path / "out"
    code, err = _run([*OUT_COMMANDS[command], "--out", str(out)], capsys)
    _check(code, err, 1, ["--out", errno.errorcode[fault]])
    assert _files(tmp_path) == set()


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes into a chmod 0500 folder")
def test_out_read_only_folder_for_real(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, err = _run(["whipple", "--out", str(ro / "out")], capsys)
    finally:
        ro.chmod(0o700)
    _check(code, err, 1, ["--out", "EACCES"])
    assert _files(ro) == set()


@pytest.mark.parametrize("command", ["whipple", "topp", "doa"])
def test_out_no_space_before_work_emulated(command, tmp_path, capsys, monkeypatch):
    """A file system with 64 KiB free is refused before any work (disk_usage emulated)."""
    monkeypatch.setattr("shutil.disk_usage", lambda path: shutil._ntuple_diskusage(1 << 16, 1 << 16, 1 << 16))
    out = tmp_path / "out"
    code, err = _run([*OUT_COMMANDS[command], "--out", str(out)], capsys)
    _check(code, err, 1, ["--out", "bytes free"])
    assert _files(tmp_path) == set()


@pytest.mark.parametrize("fault", [errno.ENOSPC, errno.EROFS, errno.EIO])
def test_write_fault_during_the_run_emulated(fault, tmp_path, capsys, monkeypatch):
    """The disk fills (or turns read-only) after the check: the writer raises, one line, status 1, no file."""
    import singletrack.analysis.io as io

    def fail(obj, path, **kwargs):
        raise OSError(fault, os.strerror(fault), str(path))

    monkeypatch.setattr(io, "save_json", fail)
    out = tmp_path / "out"
    code, err = _run(["whipple", "--out", str(out)], capsys)
    _check(code, err, 1, ["--out", errno.errorcode[fault], "summary.json"])
    assert "summary.json" not in _files(out)


def _mount_tmpfs(where: Path, size: str) -> bool:
    if os.name != "posix" or os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    where.mkdir()
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                          capture_output=True).returncode == 0


@pytest.mark.parametrize("size, check", [("64k", "bytes free"), ("1200k", "ENOSPC")])
def test_full_tmpfs_for_real(size, check, tmp_path):
    """A real full file system (the issue's ``topp --grid 4000`` on 64 KiB; then a disk that fills mid-write).

    The second case used to end in a segmentation fault: h5netcdf's ``File.__del__`` closed the
    HDF5 file a second time after the first close failed with ENOSPC. A subprocess, since that crash
    would take pytest down; root only (``mount``).
    """
    fs = tmp_path / "fs"
    if not _mount_tmpfs(fs, size):
        pytest.skip("needs root and mount for a tmpfs")
    try:
        grid = "4000" if size == "64k" else "30000"  # 30000 stages: a 2.5 MB profile.nc > 1.2 MB free
        proc = subprocess.run([sys.executable, "-m", "singletrack", "topp", "--grid", grid, "--out", str(fs / "o")],
                              capture_output=True, text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"})
        leftover = _files(fs)
    finally:
        subprocess.run(["umount", str(fs)], capture_output=True)
    _check(proc.returncode, proc.stderr, 1, ["--out", check])
    assert not [name for name in leftover if name.endswith((".nc", ".tmp"))], leftover


# ---------------------------------------------------------------------------------------------- packaging group
@pytest.mark.parametrize("argv", [["topp", "--method", "socp", "--grid", "50"]])
def test_missing_optional_package_names_the_extra(argv, tmp_path, capsys, monkeypatch):
    """A base install without cvxpy (emulated: ``sys.modules['cvxpy'] = None`` makes its import fail)."""
    monkeypatch.setitem(sys.modules, "cvxpy", None)
    out = tmp_path / "out"
    code, err = _run([*argv, "--out", str(out)], capsys)
    _check(code, err, 1, ["--method", "cvxpy", "singletrack[convex]"])
    assert _files(out) == set()


# ---------------------------------------------------------------------------------------------- refused summary
@pytest.mark.parametrize("argv, option", [(["topp", "--tire-set", "road"], "--tire-set"),
                                          (["topp", "--periodic", "--start-speed", "3"], "--periodic")])
def test_refused_run_records_why_in_an_empty_out(argv, option, tmp_path, capsys):
    import json

    out = tmp_path / "out"
    out.mkdir()
    code, err = _run([*argv, "--out", str(out)], capsys)
    _check(code, err, 2, [option])
    run = json.loads((out / "summary.json").read_text())["run"]
    assert run["exit_status"] == 2 and run["outcome"] == "refused" and option in run["message"]
    assert _files(out) == {"summary.json"}


def test_refused_run_leaves_an_earlier_run_untouched(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text('{"run": {"outcome": "completed"}}')
    code, err = _run(["topp", "--tire-set", "road", "--out", str(out)], capsys)
    _check(code, err, 2, ["--tire-set"])
    assert (out / "summary.json").read_text() == '{"run": {"outcome": "completed"}}'
    assert _files(out) == {"summary.json"}
