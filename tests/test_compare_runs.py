"""benchmarks/compare_runs.py, the check that a change left the paper's numbers unmoved: two runs
of the same scenarios are identical; a changed array, a changed metric and a missing column are
found; a column only the newer folder has is listed, not compared."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest
from scripts import load_script

from ffsat_drake import run as R

compare_runs = load_script("benchmarks/compare_runs.py")


@pytest.fixture(scope="module")
def before(tmp_path_factory):
    out = tmp_path_factory.mktemp("before")
    assert R.main(["--scenarios", "0", "4", "--duration", "0.05", "--out", str(out)]) == 0
    return out


def _edit_summary(path: Path, edit) -> None:
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    rows = [edit(dict(r)) for r in rows]
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def test_a_rerun_is_identical_and_changes_are_found(before, tmp_path, capsys):
    again = tmp_path / "again"
    assert R.main(["--scenarios", "0", "4", "--duration", "0.05", "--out", str(again)]) == 0
    assert compare_runs.differences(before, again) == []  # wall times differ: not compared

    changed = tmp_path / "changed"
    shutil.copytree(again, changed)
    with np.load(changed / "scenario_4.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["e"] = arrays["e"] + np.finfo(float).eps  # one ulp-sized move
    np.savez(changed / "scenario_4.npz", **arrays)
    _edit_summary(changed / "summary.csv", lambda r: {**r, "rms_u": r["rms_u"] + "1", "x": "1"})
    found = compare_runs.differences(before, changed)
    assert found == ["scenario_4.npz: e differs", "summary.csv differs"]
    assert "summary.csv: x is new in AFTER (not compared)" in capsys.readouterr().out

    _edit_summary(changed / "summary.csv", lambda r: {k: v for k, v in r.items() if k != "rms_e"})
    assert "summary.csv: rms_e is missing from AFTER" in compare_runs.differences(before, changed)
