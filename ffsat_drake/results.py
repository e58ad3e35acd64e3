"""The results layer (``docs/architecture.md``): one run's arrays on disk (``.npz``, written
atomically), and the metadata that says which configuration made them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ffsat_drake.config import Scenario, scenario_to_dict
from ffsat_drake.util import write_atomically


def save_results(path: Path, results: Mapping[str, np.ndarray]) -> None:
    """Writes one run's arrays as ``.npz``, atomically (temporary file, then rename)."""
    write_atomically(Path(path), lambda f: np.savez(f, **results))


def load_results(path: Path) -> dict[str, np.ndarray]:
    """Reads a run's ``.npz`` back into a dict of arrays."""
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


def meta(results: Mapping[str, np.ndarray]) -> dict:
    """The run's metadata: {"scenario" (``scenario_to_dict``), "wall_time", "versions"}."""
    return json.loads(str(results["meta"]))


def scenario_of(results: Mapping[str, np.ndarray]) -> dict:
    """The plain data of the scenario that made ``results`` (``config.scenario_to_dict``)."""
    return meta(results)["scenario"]


def matching_results(path: Path, scenario: Scenario) -> dict | None:
    """The saved results at ``path`` if their metadata records exactly this scenario."""
    try:
        results = load_results(path)
        recorded = meta(results)["scenario"]
    except (OSError, ValueError, KeyError):
        return None
    return results if recorded == scenario_to_dict(scenario) else None


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "save_results",
    "load_results",
    "meta",
    "scenario_of",
    "matching_results",
]
