"""The output folder of ``run`` and ``sweep`` (``campaigns.folder``, ``campaigns.runner``): one
command at a time (a lock, a stale one taken over), ``summary.csv`` merged over the commands
that wrote the folder, a full disk or an unwritable file reported in one line with every finished
result kept, and a damaged result or row met on resume reported and simulated again."""

import contextlib
import errno
import os
import platform
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from sweep_helpers import read_rows

from ffsat_drake import run as R
from ffsat_drake import sweep as W
from ffsat_drake.campaigns.folder import LOCK_FILE, FolderInUse, folder_lock
from ffsat_drake.results import load_results, saved_run_key

SHORT = ["--duration", "0.2", "--jobs", "1"]
#: A process that takes the folder's lock, says so and holds it until its stdin closes.
HOLDER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from ffsat_drake.campaigns.folder import folder_lock
    with folder_lock(Path(sys.argv[1])):
        print("locked", flush=True)
        sys.stdin.read()
    """
)


def _main(module, capsys, *args):
    code = module.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@contextlib.contextmanager
def _holder(folder):
    """A live process holding ``folder``'s lock (its Popen)."""
    folder.mkdir(parents=True, exist_ok=True)
    process = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(folder)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert process.stdout.readline() == "locked\n"
        yield process
    finally:
        process.stdin.close()
        process.wait(timeout=60)


def _arrays(path):
    results = load_results(path)
    results.pop("meta")
    return results


def _assert_same_arrays(a, b):
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


# ---------------------------------------------------------------------------------------------
# One command per folder.


def test_a_folder_in_use_is_refused_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "out"
    with _holder(out) as holder:
        code, stdout, err = _main(R, capsys, "--scenarios", 0, *SHORT, "--out", out)
        assert code == 2 and stdout == ""
        line = _one_line(err)
        assert f"is in use by pid {holder.pid} on host {platform.node()}" in line, line
        code, stdout, err = _main(W, capsys, "--scenarios", 0, "--seeds", 1, *SHORT, "--out", out)
        assert code == 2 and stdout == ""
        assert f"is in use by pid {holder.pid}" in _one_line(err)
        with pytest.raises(FolderInUse, match=f"pid {holder.pid}"):  # the library's way in
            R.run(scenarios=[], out=out)
        assert [p.name for p in out.iterdir()] == [LOCK_FILE]  # nothing simulated or written
    assert not any(out.iterdir())  # its holder removed the lock on its way out


def test_a_lock_is_released_and_a_stale_one_taken_over(tmp_path):
    out = tmp_path / "out"
    notes = []
    with folder_lock(out, note=notes.append):
        assert (out / LOCK_FILE).read_text() == f"pid {os.getpid()} on host {platform.node()}\n"
        with folder_lock(out, note=notes.append):  # the same process again: re-entrant
            pass
        assert (out / LOCK_FILE).exists()
    assert not (out / LOCK_FILE).exists() and notes == []
    # A holder killed outright leaves its file; the kernel has released its lock.
    with _holder(out) as holder:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=60)
    assert (out / LOCK_FILE).read_text().startswith(f"pid {holder.pid} ")
    with folder_lock(out, note=notes.append):
        assert (out / LOCK_FILE).read_text().startswith(f"pid {os.getpid()} ")
    (note,) = notes
    assert f"was left by pid {holder.pid} on host" in note and "no longer runs" in note
    assert not (out / LOCK_FILE).exists()


@pytest.mark.slow
def test_two_runs_on_one_folder_at_once(tmp_path, capsys, wait_for):
    """The audit's case: a second ``run`` while the first simulates is refused; the first
    finishes undisturbed, each scenario computed once."""
    out = tmp_path / "out"
    first = subprocess.Popen(
        [sys.executable, "-m", "ffsat_drake.run", "--scenarios", "0", "4"]
        + ["--duration", "5", "--jobs", "1", "--out", str(out)],  # long enough to meet it
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for(lambda: (out / LOCK_FILE).exists(), first, what="the first run's lock")
    code, stdout, err = _main(R, capsys, "--scenarios", 0, 4, *SHORT, "--out", out)
    assert code == 2 and f"is in use by pid {first.pid}" in _one_line(err)
    stdout, stderr = first.communicate(timeout=600)
    assert first.returncode == 0, stderr
    rows = read_rows(out / "campaign.csv")
    assert [(r["scenario"], r["duration"]) for r in rows] == [("0", "5.0"), ("4", "5.0")]


# ---------------------------------------------------------------------------------------------
# summary.csv over every command of the folder.


def test_summary_keeps_the_rows_of_an_earlier_command(tmp_path, capsys):
    out = tmp_path / "out"
    assert _main(R, capsys, "--scenarios", 0, *SHORT, "--out", out)[0] == 0
    first = (out / "summary.csv").read_text().splitlines()
    assert [line.split(",")[0] for line in first] == ["scenario", "0"]
    code, stdout, _ = _main(R, capsys, "--scenarios", 4, *SHORT, "--out", out)
    assert code == 0 and "1 to run" in stdout
    second = (out / "summary.csv").read_text().splitlines()
    assert second[:2] == first  # the header and scenario 0's row, character for character
    assert second[2].startswith("4,ok,0.01,0.001,0.0,1004,") and len(second) == 3
    summary = (out / "summary.md").read_text()
    assert "| 0 | ok |" in summary and "| 4 | ok |" in summary
    # Run again, scenario 0 (of the two) is replaced by its new run and 4 kept.
    code, _, _ = _main(R, capsys, "--scenarios", 0, *SHORT, "--seed", 7, "--out", out)
    third = (out / "summary.csv").read_text().splitlines()
    assert code == 0 and third[1].startswith("0,ok,0.0,0.0,0.0,7,") and third[2] == second[2]


def test_a_folder_of_an_earlier_version_or_of_a_grid(tmp_path, capsys):
    """A summary.csv without campaign.csv (a version before it) is replaced, and said so; a
    campaign.csv with other columns (a sweep's --vary grid) is refused before anything runs."""
    old = tmp_path / "old"
    old.mkdir()
    (old / "summary.csv").write_text("scenario,status\n7,ok\n")
    code, stdout, _ = _main(R, capsys, "--scenarios", 0, *SHORT, "--out", old)
    assert code == 0 and f"note: {old} was written by a version before campaign.csv" in stdout
    grid = tmp_path / "grid"
    grid.mkdir()
    (grid / "campaign.csv").write_text("run_key,scenario,measurement_delay\n")
    code, stdout, err = _main(R, capsys, "--scenarios", 0, *SHORT, "--out", grid)
    assert code == 2 and stdout == "" and "has other columns than this version" in _one_line(err)


# ---------------------------------------------------------------------------------------------
# A full disk, an unwritable file.


def test_a_full_disk_keeps_every_finished_result(tmp_path, capsys, monkeypatch):
    """ENOSPC from every rename (the one way a file is written, ``util.write_atomically``) once
    scenario 0's arrays are on disk: one line, exit 1, scenario 0 kept; once there is room again,
    ``--resume`` runs only scenario 4."""
    out = tmp_path / "out"
    rename = os.replace

    def full_disk(src, dst, **kwargs):
        if (out / "scenario_0.npz").exists():
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), src, None, dst)
        return rename(src, dst, **kwargs)

    monkeypatch.setattr(os, "replace", full_disk)
    code, _, err = _main(R, capsys, "--scenarios", 0, 4, *SHORT, "--out", out)
    monkeypatch.undo()
    line = _one_line(err)
    assert code == 1
    assert "fig_errors_scenario_0.png: No space left on device (ENOSPC)" in line, line
    assert "every finished run is kept" in line and "(1 of 2 done, 1 not run)" in line
    rows = read_rows(out / "campaign.csv")
    assert [(r["scenario"], r["status"]) for r in rows] == [("0", "ok")]
    saved = load_results(out / "scenario_0.npz")  # complete
    assert saved_run_key(saved) == rows[0]["run_key"]
    assert not list(out.glob(".*.tmp")) and not (out / "scenario_4.npz").exists()

    stamp = (out / "scenario_0.npz").stat().st_mtime_ns
    code, stdout, _ = _main(R, capsys, "--scenarios", 0, 4, *SHORT, "--out", out, "--resume")
    assert code == 0 and "1 already in" in stdout and "1 to run" in stdout
    assert (out / "scenario_0.npz").stat().st_mtime_ns == stamp
    statuses = [line.split(",")[:2] for line in (out / "summary.csv").read_text().splitlines()]
    assert statuses[1:] == [["0", "resumed"], ["4", "ok"]]


def test_an_unwritable_result_file(tmp_path, capsys):
    """scenario_4.npz is a folder (root may write anywhere, so a read-only file would not do):
    one line naming it, exit 1, scenario 0 kept; 4's row is kept too, but without its arrays it
    is simulated again on resume."""
    out = tmp_path / "out"
    (out / "scenario_4.npz").mkdir(parents=True)
    code, _, err = _main(R, capsys, "--scenarios", 0, 4, *SHORT, "--out", out)
    line = _one_line(err)
    assert code == 1 and "scenario_4.npz: Is a directory (EISDIR)" in line, line
    assert [r["scenario"] for r in read_rows(out / "campaign.csv")] == ["0", "4"]
    load_results(out / "scenario_0.npz")
    (out / "scenario_4.npz").rmdir()
    code, stdout, _ = _main(R, capsys, "--scenarios", 0, 4, *SHORT, "--out", out, "--resume")
    assert code == 0 and "1 already in" in stdout and "[1/1] scenario 4: ok" in stdout
    load_results(out / "scenario_4.npz")


def test_sweep_on_a_full_disk(tmp_path, capsys, monkeypatch):
    """The sweep's report cannot be written: one line, exit 1, its rows all in campaign.csv."""
    out = tmp_path / "out"
    rename = os.replace

    def full_disk(src, dst, **kwargs):
        if os.path.basename(dst) == "statistics.csv":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), src, None, dst)
        return rename(src, dst, **kwargs)

    monkeypatch.setattr(os, "replace", full_disk)
    args = ["--scenarios", 4, "--seeds", 2, *SHORT, "--no-figures", "--out", out]
    code, _, err = _main(W, capsys, *args)
    monkeypatch.undo()
    line = _one_line(err)
    assert code == 1 and "statistics.csv: No space left on device (ENOSPC)" in line, line
    assert "(2 of 2 done, 0 not run)" in line
    rows = read_rows(out / "campaign.csv")
    assert [(r["seed"], r["status"]) for r in rows] == [("1004", "ok"), ("2004", "ok")]


@pytest.fixture
def tiny_disk(tmp_path):
    """A real 160 KiB tmpfs (room for about one 0.2 s scenario and its figure), if this
    machine lets us mount one (root, and a kernel and container that allow it)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=160k", "tmpfs", str(disk)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_a_real_full_disk(tiny_disk, capsys):
    code, _, err = _main(R, capsys, "--scenarios", 0, 4, 7, *SHORT, "--out", tiny_disk)
    line = _one_line(err)
    assert code == 1 and "No space left on device (ENOSPC)" in line, line
    rows = read_rows(tiny_disk / "campaign.csv")
    assert rows and rows[0]["scenario"] == "0"
    for row in rows:  # every row whose arrays fit has them complete (written atomically)
        path = tiny_disk / f"scenario_{row['scenario']}.npz"
        if path.exists():
            assert saved_run_key(load_results(path)) == row["run_key"]
    assert (tiny_disk / "scenario_0.npz").exists()
    assert not list(tiny_disk.glob(".*.tmp"))


# ---------------------------------------------------------------------------------------------
# Damage met on resume.


def test_a_damaged_result_is_reported_and_simulated_again(tmp_path, capsys):
    out = tmp_path / "out"
    assert _main(R, capsys, "--scenarios", 0, 4, *SHORT, "--out", out)[0] == 0
    before = _arrays(out / "scenario_0.npz")
    data = (out / "scenario_0.npz").read_bytes()
    (out / "scenario_0.npz").write_bytes(data[: len(data) // 2])  # truncated
    stamp = (out / "scenario_4.npz").stat().st_mtime_ns
    code, stdout, err = _main(R, capsys, "--scenarios", 0, 4, *SHORT, "--out", out, "--resume")
    assert code == 0 and err == ""
    (note,) = [line for line in stdout.splitlines() if line.startswith("note:")]
    assert "scenario_0.npz is damaged (BadZipFile" in note
    assert note.endswith("; scenario 0 is simulated again")
    assert "1 already in" in stdout and "[1/1] scenario 0: ok" in stdout
    assert (out / "scenario_4.npz").stat().st_mtime_ns == stamp  # not redone
    _assert_same_arrays(_arrays(out / "scenario_0.npz"), before)  # the same run again


@pytest.mark.parametrize(
    "damage",
    [
        pytest.param(lambda line: b"\xff\xfe" + line[2:], id="not UTF-8"),
        pytest.param(lambda line: line.split(b",", 3)[0] + b",x\n", id="too few cells"),
        pytest.param(lambda line: line.replace(b",1000,", b",1e,"), id="not a number"),
    ],
)
def test_a_damaged_row_is_reported_and_simulated_again(damage, tmp_path, capsys):
    out = tmp_path / "out"
    assert _main(R, capsys, "--scenarios", 0, 4, *SHORT, "--out", out)[0] == 0
    path = out / "campaign.csv"
    header, row_0, row_4 = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(header + damage(row_0) + row_4)
    stamp = (out / "scenario_4.npz").stat().st_mtime_ns
    code, stdout, err = _main(R, capsys, "--scenarios", 0, 4, *SHORT, "--out", out, "--resume")
    assert code == 0 and err == ""
    (note,) = [line for line in stdout.splitlines() if line.startswith("note:")]
    assert "campaign.csv: 1 damaged line(s) left out (line 2:" in note
    assert "1 already in" in stdout and "[1/1] scenario 0: ok" in stdout
    assert (out / "scenario_4.npz").stat().st_mtime_ns == stamp
    assert path.read_bytes().startswith(header + damage(row_0) + row_4)  # appended, not rewritten
    statuses = [line.split(",")[:2] for line in (out / "summary.csv").read_text().splitlines()]
    assert statuses[1:] == [["0", "ok"], ["4", "resumed"]]
