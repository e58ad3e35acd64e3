"""What every configuration dataclass shares: a numeric field with its bound and unit
(:func:`_number`), the coercion of loaded values to the declared types (:class:`_Normalised`)
and their plain data (:func:`plain_data`).
"""

import dataclasses
import functools
import typing
from dataclasses import field

import numpy as np
from pydrake.systems.analysis import SimulatorConfig

from ffsat_drake.config.schema import fields, is_union
from ffsat_drake.util import fits_float

#: The shortest period of any sampled part (noise draws, controllers) [s]: a megahertz rate is
#: beyond any flight computer and sensor; ``config.checks`` bounds the ticks of a run besides.
MIN_PERIOD = 1e-6

# No `from __future__ import annotations` in the configuration modules: yaml_load_typed reads
# the field types, which must be real types, not strings.


def _number(
    default,
    *,
    bound: str = "",
    unit: str = "",
    min: float | None = None,  # noqa: A002 - the metadata key's name
    max: float | None = None,  # noqa: A002
    metadata_extra=None,
    **kwargs,
):
    """A dataclass field with its allowed range: ``bound`` is "" (any finite number), "> 0",
    ">= 0", "> 1", "> -1" or "[0, 1)"; ``min`` and ``max`` (if given) the smallest and the
    largest value allowed besides (inclusive); ``unit`` is shown in error messages;
    ``metadata_extra`` adds metadata (``"neutral"``: the value that leaves a run as it was, see
    :func:`neutral_fields`). All of it is plain metadata (``bound``, ``min``, ``max``, ``unit``),
    which ``config.checks`` reads and a reference of the fields can print."""
    limits = {k: v for k, v in (("min", min), ("max", max)) if v is not None}
    metadata = {"bound": bound, "unit": unit, **limits, **(metadata_extra or {})}
    if callable(default):
        return field(default_factory=default, metadata=metadata, **kwargs)
    return field(default=default, metadata=metadata, **kwargs)


def _normalise(obj) -> None:
    """Coerces ints to floats in float fields, sequences of numbers to list[float] and gains to
    float ndarrays (so ``dataclasses.replace(s, duration=5)`` is typed like a loaded value).
    Values that do not convert are left for the validator to report."""
    for f in fields(type(obj)):
        value = getattr(obj, f.name)
        if f.type is float and fits_float(value):
            setattr(obj, f.name, float(value))
        elif f.type is int and isinstance(value, np.integer):
            setattr(obj, f.name, int(value))
        elif f.type == list[float]:
            try:
                items = list(value)
            except TypeError:
                continue
            if all(fits_float(x) for x in items):
                setattr(obj, f.name, [float(x) for x in items])
        elif f.type == list[list[float]] and isinstance(value, list | tuple):
            rows = [list(row) if isinstance(row, list | tuple) else row for row in value]
            if all(isinstance(row, list) and all(map(fits_float, row)) for row in rows):
                setattr(obj, f.name, [[float(x) for x in row] for row in rows])
        elif f.type == dict[str, float] and isinstance(value, dict):
            setattr(obj, f.name, {k: float(v) if fits_float(v) else v for k, v in value.items()})
        elif f.type is np.ndarray:
            try:
                setattr(obj, f.name, np.array(value, dtype=float))
            except (TypeError, ValueError, OverflowError):
                pass


def shown(value):
    """A value as the user wrote it (arrays as lists), for messages."""
    return value.tolist() if isinstance(value, np.ndarray) else value


class _Normalised:
    def __post_init__(self):
        _normalise(self)


@functools.cache
def _form(kind) -> tuple:
    """What :func:`plain_data` needs of a declared type, worked out once per type."""
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if is_union(kind):
        return ("union", args[0])
    if origin is list:
        return ("list", args[0])
    if origin is dict:
        return ("dict", args[1])
    return ("float",) if kind is float else ("other",)


_is_dataclass_type = functools.cache(dataclasses.is_dataclass)


def plain_data(value, kind):
    """``value`` of the declared type ``kind`` (a dataclass, a Union of them, a field's type) as
    plain data in pydrake's ``yaml_dump_typed`` form: every field, an alternative other than a
    Union's first tagged under ``_tag`` (``tests/test_config.py`` checks the two agree on every
    shipped scenario)."""
    if type(value) in (float, str):  # the most leaves: as they are
        return value
    form = _form(kind)
    if form[0] == "union":
        data = plain_data(value, type(value))
        if type(value) is not form[1] and isinstance(data, dict):
            data["_tag"] = f"!{type(value).__name__}"
        return data
    if _is_dataclass_type(type(value)):
        return {f.name: plain_data(getattr(value, f.name), f.type) for f in fields(type(value))}
    if isinstance(value, SimulatorConfig):
        return {f.name: getattr(value, f.name) for f in fields(SimulatorConfig)}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if form[0] == "list" and isinstance(value, list | tuple):
        return [plain_data(x, form[1]) for x in value]
    if form[0] == "dict" and isinstance(value, dict):
        return {k: plain_data(v, form[1]) for k, v in value.items()}
    if form[0] == "float" and isinstance(value, int | float | np.floating | np.integer):
        return float(value)
    if isinstance(value, np.generic):
        return value.item()
    return value
