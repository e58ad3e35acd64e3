"""The repository's scripts outside the package (``studies/``, ``benchmarks/``) as modules, for
their tests: they are run as files, not imported as a package."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).parents[1]


def load_script(relative: str) -> ModuleType:
    """The script at ``relative`` (from the repository's top, e.g.
    ``"studies/migrate_run_keys.py"``), executed as a module of its file's name."""
    path = ROOT / relative
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
