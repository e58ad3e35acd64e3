"""The output folder of ``sweep`` (``campaigns.folder``, ``campaigns.runner``): one command at a
time (a lock, a stale one taken over), a full disk reported in one line with every finished
result kept."""

import contextlib
import errno
import os
import platform
import signal
import subprocess
import sys
import textwrap

from sweep_helpers import read_rows

from ffsat_drake import sweep as W
from ffsat_drake.campaigns.folder import LOCK_FILE, folder_lock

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


# ---------------------------------------------------------------------------------------------
# One command per folder.


def test_a_folder_in_use_is_refused_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "out"
    with _holder(out) as holder:
        code, stdout, err = _main(W, capsys, "--scenarios", 0, "--seeds", 1, *SHORT, "--out", out)
        assert code == 2 and stdout == ""
        line = _one_line(err)
        assert f"is in use by pid {holder.pid} on host {platform.node()}" in line, line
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


# ---------------------------------------------------------------------------------------------
# A full disk.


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
