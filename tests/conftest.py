"""Fixtures shared by the test modules."""

from __future__ import annotations

import pytest

from ffsat_drake.config import load_scenarios


@pytest.fixture(scope="session")
def paper():
    """The paper's nine scenarios (Table 1), by id. Scenarios are values: a test that needs a
    variant makes one (``config.with_changes``, ``dataclasses.replace``), never mutates these."""
    return load_scenarios()
