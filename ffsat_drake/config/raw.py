"""The strict check of raw YAML (``config.reading``'s plain data) against a configuration
dataclass, before one ``yaml_load_typed`` call reads it: every key must be a field, every tag an
alternative, every leaf of its field's type, so that a mistake names its key and value in one
line (Drake's own loader would stop at the first mismatch with a message of its internals).
Written on ``config.schema``'s walk; used for scenario files (``config.files``, with the hints
of the old flat format) and campaign files (``config.campaign``).
"""

import dataclasses
import typing
from collections.abc import Mapping

import numpy as np

import ffsat_drake.config.schema as schema
from ffsat_drake.config.checks import ConfigError
from ffsat_drake.util import brief, clipped, fits_float, is_integer


@dataclasses.dataclass(frozen=True)
class Hints:
    """What to say of a key or value of an older form of the file (by dotted key): where a
    key moved, what to write for a string where a mapping is now, a leaf whose form changed."""

    moved_keys: Mapping[str, str] = dataclasses.field(default_factory=dict)
    moved_values: Mapping[str, str] = dataclasses.field(default_factory=dict)
    changed_forms: Mapping[str, str] = dataclasses.field(default_factory=dict)


def fits(kind, value) -> bool:
    """Whether raw YAML ``value`` has the shape of the plain type ``kind`` (numbers, bool,
    str, and lists, mappings and Unions of them)."""
    if kind is float:
        return fits_float(value)
    if kind is int:
        return is_integer(value)
    if kind is bool:
        return isinstance(value, bool)
    if kind is str:
        return isinstance(value, str)
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin is list:
        return isinstance(value, list) and all(fits(args[0], v) for v in value)
    if origin is dict:
        return isinstance(value, dict) and all(
            fits(args[0], k) and fits(args[1], v) for k, v in value.items()
        )
    if schema.is_union(kind):
        return any(fits(a, value) for a in args)
    return True


def _leaf_ok(f: schema.Field, value) -> tuple[bool, str]:
    """Whether a raw YAML leaf fits field ``f``, and what it wants in words (its metadata's
    ``allowed``, else its type's)."""
    kind, allowed = f.type, f.metadata.get("allowed")
    if kind is np.ndarray:
        try:
            ok = not isinstance(value, (str, bool)) and np.array(value, dtype=float).ndim <= 2
        except (TypeError, ValueError, OverflowError):
            ok = False
        return ok, allowed or (
            "a gain (a number, a list of m numbers, or an m x m list of lists of numbers; m "
            "task outputs)"
        )
    if kind == list[list[float]]:
        return True, ""  # the validator's (unit 3-vectors)
    words = {
        float: "a number (an integer too large for a float is not)",
        int: "an integer",
        bool: "true or false",
        str: "a string",
        list[float]: "a list of numbers",
        dict[str, float]: "a mapping of joint names to numbers",
        typing.Union[bool, str]: "true, false or a string",  # noqa: UP007 (Payload.known)
    }
    return fits(kind, value), allowed or words.get(kind, f"of the type {kind}")


def _part_hint(part, alternatives) -> str:
    """What a part's mapping may hold, in words (its keys; the other alternatives' tags)."""
    keys = ", ".join(schema.field_map(type(part))) or f"no keys ({type(part).__name__})"
    others = [tag for tag, t in schema.tags(alternatives).items() if not isinstance(part, t)]
    return keys + (f"; or another alternative: {', '.join(others)}" if others else "")


def check_raw(mapping, current, *, prefix: str, where: dict, hints: Hints = Hints()) -> dict:
    """``mapping`` (raw YAML of the part whose present value is ``current``) checked key by key
    against the types (``schema``): unknown keys (with where an old key moved, ``hints``),
    unknown tags and leaves of the wrong type raise ConfigError. Returns it with its tags
    normalised: every part that has alternatives names the one it means (an untagged mapping:
    the present one), a part without alternatives has none (Drake takes no tag there)."""
    fields = schema.field_map(type(current))
    result = {}
    for key, value in mapping.items():
        dotted = f"{prefix}{key}"
        if key == "_tag":
            continue
        if key not in fields:
            moved = hints.moved_keys.get(dotted)
            hint = (
                f"it moved: write {moved}" if moved else f"allowed keys: {_part_hint(current, ())}"
            )
            raise ConfigError(
                f"unknown key {brief(dotted)} (value {brief(value)}); {hint}",
                key=dotted,
                value=value,
                **where,
            )
        f = fields[key]
        item_type = f.item
        if item_type is not None:
            if not isinstance(value, list):
                raise ConfigError(
                    f"{dotted} = {brief(value)}: must be a list of mappings of "
                    f"{_part_hint(item_type(), ())}",
                    key=dotted,
                    value=value,
                    **where,
                )
            items = []
            for i, item in enumerate(value):
                if not isinstance(item, Mapping) or "_tag" in item:
                    raise ConfigError(
                        f"{dotted}[{i}] = {brief(item)}: must be a mapping of "
                        f"{_part_hint(item_type(), ())}",
                        key=f"{dotted}[{i}]",
                        value=item,
                        **where,
                    )
                items.append(
                    check_raw(item, item_type(), prefix=f"{dotted}[{i}].", where=where, hints=hints)
                )
            result[key] = items
            continue
        if not f.is_part:
            ok, wanted = _leaf_ok(f, value)
            if not ok:
                changed = dotted in hints.changed_forms and isinstance(value, list)
                hint = hints.changed_forms[dotted] if changed else f"must be {wanted}"
                raise ConfigError(
                    f"{dotted} = {brief(value)}: {hint}", key=dotted, value=value, **where
                )
            result[key] = value
            continue
        alternatives = f.alternatives
        part = getattr(current, key)
        if not isinstance(value, Mapping):
            if dotted in hints.moved_values and isinstance(value, str):
                hint = hints.moved_values[dotted].replace("%s", clipped(value))
            else:
                hint = f"must be a mapping of {_part_hint(part, alternatives)}"
            raise ConfigError(
                f"{dotted} = {brief(value)}: {hint}", key=dotted, value=value, **where
            )
        tag = value.get("_tag")
        if tag is not None:
            names = schema.tags(alternatives)
            if not isinstance(tag, str) or tag not in names:
                raise ConfigError(
                    f"{dotted}: unknown tag {clipped(str(tag))}; allowed: {', '.join(names)}",
                    key=dotted,
                    value=tag,
                    **where,
                )
            if not isinstance(part, names[tag]):
                part = names[tag]()
        try:
            checked = check_raw(value, part, prefix=f"{dotted}.", where=where, hints=hints)
        except ConfigError as e:
            names = schema.tags(alternatives)
            others = [t for t, kind in names.items() if not isinstance(part, kind)]
            nested = e.key and e.key.count(".") == dotted.count(".") + 1
            if tag is None and others and nested and "unknown key" in str(e):
                raise ConfigError(
                    f"{e.args[0].split(': ', 1)[-1]}; a key of another alternative needs its "
                    f"tag ({', '.join(others)})",
                    key=e.key,
                    value=e.value,
                    **where,
                ) from None
            raise
        if f.tagged:
            checked["_tag"] = schema.tag(type(part))
        result[key] = checked
    return result
