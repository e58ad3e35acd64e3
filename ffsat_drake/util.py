"""The base layer (``docs/architecture.md``): the one number check and the one atomic file writer
that every other layer uses. Imports nothing from the package.
"""

from __future__ import annotations

import io
import math
import os
import sys
import tempfile
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np


def is_real(value) -> bool:
    """A real number (Python or numpy; not a bool, whose arithmetic would pass silently)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def is_finite(value) -> bool:
    """A finite real number (:func:`is_real`, neither inf nor nan, and an integer small enough
    to be a float: ``10**400`` is not, as ``float(10**400)`` overflows)."""
    try:
        return is_real(value) and math.isfinite(value)
    except OverflowError:
        return False


def fits_float(value) -> bool:
    """A real number that is a float or becomes one: inf and nan do, an integer of 400 digits
    does not (``float(10**400)`` overflows)."""
    return is_real(value) and (is_finite(value) or not is_integer(value))


def is_integer(value) -> bool:
    """An integer (Python or numpy; not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


#: How much of a value an error message quotes (characters), then "…".
MESSAGE_VALUE_CHARS = 80


def clipped(text: str, limit: int = MESSAGE_VALUE_CHARS) -> str:
    """``text`` if it is at most ``limit`` characters, else its first ``limit`` and "…"."""
    return text if len(text) <= limit else text[:limit] + "…"


def brief(value, limit: int = MESSAGE_VALUE_CHARS) -> str:
    """``repr(value)`` for a message: the whole of it when it is at most ``limit`` characters,
    else its first ``limit`` characters and "…". Strings, lists, tuples and mappings are
    rendered only as far as needed, so a huge value (a 1 MiB string, a list expanded from YAML
    aliases) costs no more than a short one; the one helper every error message uses."""
    return clipped(_bounded_repr(value, limit + 1), limit)


def _bounded_repr(value, budget: int) -> str:
    """``repr(value)``, or a prefix of it at least ``budget`` characters long."""
    budget = max(budget, 1)
    if isinstance(value, str):
        return repr(value[:budget])
    if isinstance(value, list | tuple | dict) and type(value) in (list, tuple, dict):
        brackets = {list: "[]", tuple: "()", dict: "{}"}[type(value)]
        parts, used = [], 1
        items = value.items() if isinstance(value, dict) else value
        for item in items:
            if used > budget:
                break
            if isinstance(value, dict):
                key = _bounded_repr(item[0], budget - used)
                text = f"{key}: {_bounded_repr(item[1], budget - used - len(key))}"
            else:
                text = _bounded_repr(item, budget - used)
            parts.append(text)
            used += len(text) + 2
        single = "," if isinstance(value, tuple) and len(value) == 1 else ""
        return brackets[0] + ", ".join(parts) + single + brackets[1]
    try:
        return repr(value)
    except ValueError:  # an int beyond Python's int-to-str digit limit
        return f"<an integer of {value.bit_length()} bits>"


def write_atomically(path: Path, write: Callable[[io.IOBase], None], mode: str = "wb") -> None:
    """Calls ``write(f)`` on a temporary file next to ``path`` (text modes in UTF-8), then
    renames it to ``path``: a reader sees the old file or the whole new one, never a partial
    one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, encoding=None if "b" in mode else "utf-8") as f:
            write(f)
        os.chmod(tmp, 0o666 & ~_umask())  # as open() would make it (mkstemp makes it 0600)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save_figure(fig, path: Path, *, dpi: int = 120) -> Path:
    """Writes a matplotlib figure as PNG at ``path`` atomically (:func:`write_atomically`) after
    ``tight_layout``. A figure made by ``pyplot`` is closed afterwards (pyplot keeps a reference
    to it otherwise); a plain ``matplotlib.figure.Figure`` needs no closing."""
    path = Path(path)
    try:
        fig.tight_layout()
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=dpi)
        write_atomically(path, lambda f: f.write(buffer.getvalue()))
    finally:
        pyplot = sys.modules.get("matplotlib.pyplot")
        if pyplot is not None:  # a no-op for a figure pyplot does not manage
            pyplot.close(fig)
    return path


def check_number(name: str, value, *, minimum: float, inclusive: bool, unit: str = "") -> float:
    """``value`` as a float if it is a finite number above ``minimum`` (or equal to it, with
    ``inclusive``); ValueError naming ``name``, the value and what is allowed otherwise. The
    systems' argument check (the scenario files have theirs in ``config.checks``)."""
    ok = is_finite(value) and (value >= minimum if inclusive else value > minimum)
    if not ok:
        relation = ">=" if inclusive else ">"
        raise ValueError(
            f"{name} = {value!r}; expected a finite number {relation} {minimum:g}{unit}"
        )
    return float(value)


def package_version(name: str) -> str:
    """The installed version of distribution ``name``, or "unknown"."""
    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


def format_duration(seconds: float) -> str:
    """A duration for people: "42 s", "3 min 05 s", "2 h 07 min"."""
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"
