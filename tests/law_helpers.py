"""The paper's controller for the tests that build it alone, with its settings' defaults taken
from ``config.IoDecoupling`` (where they are written, once)."""

from __future__ import annotations

from ffsat_drake.builders import io_decoupling_arguments
from ffsat_drake.config import IoDecoupling
from ffsat_drake.io_decoupling import InputOutputDecouplingController


def paper_controller(**overrides) -> InputOutputDecouplingController:
    """``InputOutputDecouplingController(**overrides)`` with every setting not in ``overrides``
    from ``IoDecoupling()``, but ``mode`` "continuous" (the ideal law these tests check)."""
    arguments = io_decoupling_arguments(IoDecoupling(mode="continuous"))
    return InputOutputDecouplingController(**{**arguments, **overrides})
