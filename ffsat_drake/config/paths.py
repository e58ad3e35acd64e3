"""Dotted paths into the :class:`~ffsat_drake.config.types.Scenario` tree, for the campaigns'
``--vary PATH=V1,V2,...`` grid: read a field, parse a value to its type, and set it.

A path is the field names from ``Scenario`` down, joined by dots: ``measurement_delay``,
``noise.delta_v``, ``joint_sensor.ticks_per_revolution``, ``simulator_config.accuracy``. A
segment may also index a list (``robot.end_effectors.0.trajectory.radius``) or name a key of a
mapping (``robot.initial_joint_positions.joint1``). A field of a tagged alternative (a
``typing.Union`` such as ``controller`` or ``joint_sensor``) is a field of the alternative the
scenario has: ``controller.kp`` of a ``!GjmRmrc`` scenario is an error that says so.

Everything is read from the dataclass tree itself (the field type hints, pydrake's ``__fields__``
for ``SimulatorConfig``), so a field added to ``Scenario`` can be varied without a change here.
Leaves are int, float, bool and str fields, and the paper law's gains (a number, or a list of one
per task output).
"""

import copy
import dataclasses
import json
import typing
from collections.abc import Mapping

import numpy as np

from ffsat_drake.config.checks import ConfigError, validate
from ffsat_drake.config.schema import Field, field_map, is_structure
from ffsat_drake.config.types import Scenario
from ffsat_drake.util import brief, clipped, is_integer, is_real

#: The leaf types a value can be parsed to (a gain, ``np.ndarray``, is set as a scalar float).
#: ``Payload.known``: true, false or a string ("identified").
BOOL_OR_STR = typing.Union[bool, str]  # noqa: UP007 (the declared type, as config.types has it)
LEAF_TYPES = (int, float, bool, str, np.ndarray, BOOL_OR_STR)

_TRUE, _FALSE = ("true", "yes", "on"), ("false", "no", "off")
#: The longest field path (the longest real one has ~50 characters).
MAX_PATH_CHARS = 200


def split_path(path: str) -> tuple[str | int, ...]:
    """The segments of a dotted path: names, and integers for list indices. ConfigError if a
    segment is empty."""
    if isinstance(path, str) and len(path) > MAX_PATH_CHARS:
        raise ConfigError(f"{brief(path)}: a field path has at most {MAX_PATH_CHARS} characters")
    if not isinstance(path, str) or not path or any(not s for s in path.split(".")):
        raise ConfigError(
            f"{brief(path)}: a field path is names joined by dots, e.g. noise.delta_v or "
            "joint_sensor.ticks_per_revolution"
        )
    return tuple(int(s) if s.isdigit() else s for s in path.split("."))


def _fields(node) -> dict[str, Field] | None:
    """A structure's fields by name (a dataclass, or a pydrake serializable such as
    SimulatorConfig: ``schema.field_map``); None for anything else."""
    return field_map(type(node)) if is_structure(type(node)) else None


def _walk(scenario: Scenario, path: str) -> tuple[tuple[str | int, ...], object, object]:
    """(segments, value, declared type) of the field at ``path``; ConfigError naming the path
    and what is there instead."""
    segments = split_path(path)
    node, kind, tagged, walked = scenario, Scenario, False, "the scenario"
    for depth, segment in enumerate(segments, start=1):
        fields = _fields(node)
        if fields is not None:
            if segment not in fields:
                names = f"its fields: {', '.join(fields)}" if fields else "it has no fields"
                if tagged:
                    where = f"scenario {scenario.id}'s {walked} is !{type(node).__name__}, which"
                else:
                    where = f"{walked} ({type(node).__name__})"
                raise ConfigError(f"{path}: {where} has no field {brief(segment)} ({names})")
            f = fields[segment]
            node, kind, tagged = getattr(node, segment), f.type, f.tagged
        elif isinstance(node, list):
            if not isinstance(segment, int) or segment >= len(node):
                raise ConfigError(
                    f"{path}: {walked} is a list of {len(node)}; index it with 0-{len(node) - 1}"
                )
            node, kind, tagged = node[segment], (typing.get_args(kind) or (object,))[0], False
        elif isinstance(node, dict):
            if str(segment) not in node:
                raise ConfigError(f"{path}: {walked} has no key {brief(segment)}; its keys: "
                                  f"{clipped(', '.join(map(str, node)))}")  # fmt: skip
            node, kind = node[str(segment)], (typing.get_args(kind) or (str, object))[-1]
            tagged = False
        else:
            raise ConfigError(
                f"{path}: {walked} is a single value, it has no field {brief(segment)}"
            )
        walked = ".".join(map(str, segments[:depth]))
    return segments, node, kind


def get_path(scenario: Scenario, path: str):
    """The value of the field at ``path`` in ``scenario`` (ConfigError if there is none)."""
    return _walk(scenario, path)[1]


def path_type(scenario: Scenario, path: str) -> type:
    """The declared type of the field at ``path``; ConfigError unless it is a leaf a value can
    be parsed to (:data:`LEAF_TYPES`)."""
    _, value, kind = _walk(scenario, path)
    if kind not in LEAF_TYPES:
        names = ", ".join(_fields(value) or ()) or (
            "an index" if isinstance(value, list) else "a key" if isinstance(value, dict) else ""
        )
        raise ConfigError(
            f"{path} is not a single value ({type(value).__name__}); name one of its "
            f"parts{': ' + names if names else ''}"
        )
    return kind


def parse_value(scenario: Scenario, path: str, value):
    """``value`` as the type of the field at ``path``: text (from the command line, or a YAML
    string) is parsed, a YAML number or bool is checked. ConfigError (naming the path, the value
    and the type) if it does not fit. A gain (``np.ndarray``) is a number, a float, or a list
    of numbers (text ``[1, 2, 3]``), a tuple of floats (hashable: a grid point's label); its
    size is the validator's to check."""
    kind = path_type(scenario, path)
    if kind is np.ndarray:
        return _gain(path, value)
    if kind == BOOL_OR_STR:  # a word of true or false is the bool, any other text the string
        if isinstance(value, str) and value.strip().lower() not in _TRUE + _FALSE:
            return value.strip()
        kind = bool
    target = kind
    if isinstance(value, str) and target is not str:
        text = value.strip()
        try:
            if target is bool:
                if text.lower() not in _TRUE + _FALSE:
                    raise ValueError(text)
                return text.lower() in _TRUE
            return target(text)
        except ValueError:
            pass
    elif target is bool and isinstance(value, bool | np.bool_):
        return bool(value)
    elif target is int and is_integer(value):
        return int(value)
    elif target is float and is_real(value):
        return float(value)
    elif target is str and isinstance(value, str):
        return value
    what = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}[target]
    raise ConfigError(f"{path} = {brief(value)}: must be {what} (the field's type)")


def _gain(path: str, value) -> float | tuple[float, ...]:
    """A gain's value from the command line or a YAML grid: a number, or a list of them."""
    if isinstance(value, str):
        text = value.strip()
        try:
            value = json.loads(text) if text.startswith("[") else float(text)
        except (ValueError, RecursionError):  # RecursionError: "[[[[…" nested too deeply
            pass
    if is_real(value):
        return float(value)
    if isinstance(value, list | tuple) and value and all(map(is_real, value)):
        return tuple(float(x) for x in value)
    raise ConfigError(
        f"{path} = {brief(value)}: must be a number or a list of numbers such as [1, 2, 3] (the "
        "field's type: a gain)"
    )


def _replaced(node, segments: tuple, value):
    """A copy of ``node`` with the field at ``segments`` set to ``value``: every structure on
    the way is copied (dataclasses.replace, new lists and dicts), none is changed."""
    if not segments:
        return value
    head, rest = segments[0], segments[1:]
    if isinstance(node, list | dict):
        key = str(head) if isinstance(node, dict) else head
        copied = copy.copy(node)
        copied[key] = _replaced(node[key], rest, value)
        return copied
    child = _replaced(getattr(node, head), rest, value)
    if dataclasses.is_dataclass(node):
        return dataclasses.replace(node, **{head: child})
    copied = copy.copy(node)  # a pydrake serializable (SimulatorConfig)
    setattr(copied, head, child)
    return copied


def set_path(scenario: Scenario, path: str, value) -> Scenario:
    """A new scenario with the field at ``path`` set to ``value`` (parsed by
    :func:`parse_value`); ``scenario`` is left as it was. Not validated: see
    :func:`with_paths`."""
    parsed = parse_value(scenario, path, value)
    return _replaced(scenario, _walk(scenario, path)[0], parsed)


def with_paths(scenario: Scenario, values: Mapping[str, object]) -> Scenario:
    """``scenario`` with each path of ``values`` set (in order), then validated
    (``config.validate``: the fields' bounds), so a bad value is a ConfigError before anything
    runs."""
    for path, value in values.items():
        scenario = set_path(scenario, path, value)
    return validate(scenario)
