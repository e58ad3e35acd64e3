"""The results layer (``docs/architecture.md``): one run's arrays on disk (``.npz``, written
atomically), and the metadata that says which configuration made them (and, for ``run``, the
run key of ``campaigns.plan.run_key`` that identifies it on resume).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ffsat_drake.util import write_atomically


def save_results(
    path: Path, results: Mapping[str, np.ndarray], *, run_key: str | None = None
) -> None:
    """Writes one run's arrays as ``.npz``, atomically (temporary file, then rename), with
    ``run_key`` (if given) added to ``meta`` (:func:`saved_run_key`); the arrays are as given."""
    if run_key is not None:
        results = {**results, "meta": np.array(json.dumps({**meta(results), "run_key": run_key}))}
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


def saved_run_key(results: Mapping[str, np.ndarray]) -> str | None:
    """The run key :func:`save_results` recorded in ``results`` (None if it recorded none)."""
    return meta(results).get("run_key")


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "save_results",
    "load_results",
    "meta",
    "scenario_of",
    "saved_run_key",
]
