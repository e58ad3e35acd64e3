"""Rewrites a campaign folder's run keys from the form before run keys hashed the model's bytes
(the model file's path stood in the hash) to today's ``campaigns.plan.run_key``, so a campaign
begun before resumes instead of running again. Every row is kept as it was but its key.

    python studies/migrate_run_keys.py CAMPAIGN.yaml OUT_DIR [CAMPAIGN.yaml OUT_DIR ...]

The shipped studies were migrated once with it (``tests/test_migrate_run_keys.py`` checks that
the migration keeps every row); it is kept for users' own campaign folders. Only the rows of
runs the campaign file plans are rewritten: a row it does not plan keeps its key. Migrate a
folder only if its model files are unchanged since its runs were made: an old key cannot tell.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from ffsat_drake.campaigns.plan import load_campaign, plan
from ffsat_drake.campaigns.store import CAMPAIGN_FILE
from ffsat_drake.config import Scenario, scenario_to_dict, without_neutral
from ffsat_drake.util import write_atomically


def legacy_run_key(scenario: Scenario) -> str:
    """The run key before it hashed the model's content (commit 1ecc281 and earlier)."""
    data = without_neutral(scenario_to_dict(scenario))
    data.pop("description", None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def key_changes(campaign_file: Path) -> dict[str, str]:
    """Old key -> today's key of every run ``campaign_file`` plans."""
    return {legacy_run_key(run.scenario): run.key for run in plan(load_campaign(campaign_file))}


def rekey(text: str, changes: dict[str, str]) -> tuple[str, int]:
    """``campaign.csv`` text with each row's key (its first column) replaced as ``changes``
    says, every other byte as it was; and the number of rows changed."""
    lines = text.splitlines(keepends=True)
    if not lines or not lines[0].startswith("run_key,"):
        raise ValueError("not a campaign.csv: its first column is not run_key")
    changed = 0
    for i, line in enumerate(lines[1:], start=1):
        key, sep, rest = line.partition(",")
        if sep and key in changes:
            lines[i] = changes[key] + sep + rest
            changed += 1
    return "".join(lines), changed


def migrate(campaign_file: Path, out: Path) -> int:
    """Rewrites ``out/campaign.csv`` (atomically) with today's keys; returns the rows changed."""
    path = Path(out) / CAMPAIGN_FILE
    text, changed = rekey(path.read_text(encoding="utf-8"), key_changes(Path(campaign_file)))
    write_atomically(path, lambda f: f.write(text), mode="w")
    return changed


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or len(args) % 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    for campaign_file, out in zip(args[::2], args[1::2], strict=True):
        print(f"{out}: {migrate(Path(campaign_file), Path(out))} row(s) rekeyed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
