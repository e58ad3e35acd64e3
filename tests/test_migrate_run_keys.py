"""studies/migrate_run_keys.py, run once on the shipped studies when run keys began to hash the
model's bytes: it keeps every row as it was but its key, and a folder migrated is one that
resumes (its rows are exactly the runs its campaign file plans, tests/test_sweep.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from scripts import load_script

from ffsat_drake.campaigns.store import CAMPAIGN_FILE

migration = load_script("studies/migrate_run_keys.py")
STUDIES = Path(__file__).parents[1] / "studies"
SHIPPED = [
    ("laws/campaign.yaml", "laws"),
    *((f"disturbances/{name}.yaml", f"disturbances/{name}") for name in (
        "encoders", "delay", "delay_seeds", "base_attitude", "base_rate", "payload")),
]  # fmt: skip


@pytest.mark.parametrize("campaign_file, folder", SHIPPED)
def test_the_migration_keeps_every_shipped_row(campaign_file, folder, tmp_path):
    """The shipped file taken back to its old keys (the inverse mapping) and migrated again is
    the shipped file byte for byte: every row kept, each key mapped one to one."""
    changes = migration.key_changes(STUDIES / campaign_file)
    assert len(set(changes.values())) == len(changes)  # one to one
    shipped = (STUDIES / folder / CAMPAIGN_FILE).read_text(encoding="utf-8")
    old, count = migration.rekey(shipped, {new: old for old, new in changes.items()})
    assert count == len(shipped.splitlines()) - 1  # every row had a key of today's plan
    (tmp_path / CAMPAIGN_FILE).write_text(old, encoding="utf-8")
    assert migration.migrate(STUDIES / campaign_file, tmp_path) == count
    assert (tmp_path / CAMPAIGN_FILE).read_text(encoding="utf-8") == shipped


def test_rekey_changes_only_the_first_column_of_planned_rows():
    text = 'run_key,x,error\naaaa,1.5,"a, b"\nbbbb,2,\ncccc,3,\n'
    new, count = migration.rekey(text, {"aaaa": "1111", "cccc": "3333", "zzzz": "9"})
    assert (new, count) == ('run_key,x,error\n1111,1.5,"a, b"\nbbbb,2,\n3333,3,\n', 2)
    with pytest.raises(ValueError, match="first column is not run_key"):
        migration.rekey("scenario,x\n1,2\n", {})
