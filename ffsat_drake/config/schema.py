"""The one walk over a configuration type tree (a :class:`~ffsat_drake.config.types.Scenario`,
a campaign): its fields, each with its declared type, its metadata and what kind of node it is
(a leaf; a part, a dataclass or a tagged ``typing.Union`` of them; a list of parts; pydrake's
``SimulatorConfig``), and, given a value, the values.

Every reader of the tree is written on it: the strict reading of raw YAML (``config.files``),
the dotted ``--vary`` paths (``config.paths``), the validator (``config.checks``), the plain
data and the neutral fields of a run key (``config.fields``, ``config.types``). Each keeps only
what is its own (the loader's messages, the validator's bounds, the path parser's indexing).
The tables are computed once per type.
"""

import dataclasses
import functools
import types
import typing
from collections.abc import Iterator, Mapping

from pydrake.systems.analysis import SimulatorConfig

# No `from __future__ import annotations`: the field types are read as real types.


@dataclasses.dataclass(frozen=True)
class Field:
    """One field of a configuration type, as every reader of the tree sees it.

    Attributes:
        name: the field's name.
        type: its declared type (an ``Optional`` unwrapped: see ``optional``).
        metadata: its dataclass metadata (bounds, unit, ``"neutral"``, ...; {} for
            ``SimulatorConfig``'s fields, a C++ type).
        alternatives: a part's dataclasses: one (a nested dataclass, or ``SimulatorConfig``),
            several (a tagged ``typing.Union``, YAML ``!Tag {...}``); () for a leaf.
        item: the dataclass of a list of parts (``Robot.end_effectors``), else None.
        optional: declared ``Optional[...]`` (None allowed, as a campaign's fields).
        declared: the ``dataclasses.Field`` itself (None for ``SimulatorConfig``'s).
    """

    name: str
    type: object
    metadata: Mapping
    alternatives: tuple = ()
    item: type | None = None
    optional: bool = False
    declared: dataclasses.Field | None = None

    @property
    def is_part(self) -> bool:
        """A nested part, read from a mapping."""
        return bool(self.alternatives)

    @property
    def tagged(self) -> bool:
        """A part with alternatives, chosen by a tag."""
        return len(self.alternatives) > 1

    def default(self):
        """The field's default value (a fresh one)."""
        f = self.declared
        return f.default_factory() if f.default is dataclasses.MISSING else f.default


def is_structure(kind) -> bool:
    """A type with fields: a dataclass or ``SimulatorConfig``."""
    return kind is SimulatorConfig or (isinstance(kind, type) and dataclasses.is_dataclass(kind))


def is_union(kind) -> bool:
    """A ``typing.Union`` (or ``X | Y``)."""
    return typing.get_origin(kind) in (typing.Union, types.UnionType)


def _field(name: str, kind, metadata, declared) -> Field:
    optional = False
    if is_union(kind) and type(None) in typing.get_args(kind):
        rest = tuple(a for a in typing.get_args(kind) if a is not type(None))
        kind, optional = (rest[0] if len(rest) == 1 else typing.Union[rest]), True  # noqa: UP007
    if is_union(kind) and all(map(is_structure, typing.get_args(kind))):
        alternatives = typing.get_args(kind)
    else:
        alternatives = (kind,) if is_structure(kind) else ()
    item = None
    if typing.get_origin(kind) is list and is_structure(typing.get_args(kind)[0]):
        item = typing.get_args(kind)[0]
    return Field(name, kind, metadata, alternatives, item, optional, declared)


@functools.cache
def fields(kind) -> tuple[Field, ...]:
    """The fields of the dataclass (or ``SimulatorConfig``) ``kind``, in declaration order."""
    if kind is SimulatorConfig:
        return tuple(_field(f.name, f.type, {}, None) for f in SimulatorConfig.__fields__)
    hints = typing.get_type_hints(kind)
    return tuple(
        _field(f.name, hints.get(f.name, f.type), f.metadata, f) for f in dataclasses.fields(kind)
    )


@functools.cache
def field_map(kind) -> dict[str, Field]:
    """:func:`fields` by name (the caller must not change the mapping)."""
    return {f.name: f for f in fields(kind)}


def tag(kind) -> str:
    """The YAML tag of an alternative: ``!LowPass``."""
    return f"!{kind.__name__}"


@functools.cache
def tags(alternatives: tuple) -> dict[str, type]:
    """tag -> alternative, in the Union's order."""
    return {tag(t): t for t in alternatives}


def walk_types(kind, prefix: str = "") -> Iterator[tuple[str, type, Field]]:
    """(dotted path, the type that declares it, the field) for every field of the type tree
    under ``kind``, depth first in declaration order: a part's fields after it, each
    alternative's in turn (``controller.ki`` is the field ``ki`` of ``IoDecoupling``), a list
    of parts' item fields under ``path[]`` (``robot.end_effectors[].frame``)."""
    for f in fields(kind):
        path = prefix + f.name
        yield path, kind, f
        for alternative in f.alternatives:
            yield from walk_types(alternative, path + ".")
        if f.item is not None:
            yield from walk_types(f.item, path + "[].")


def walk(value, prefix: str = "", *, index: str = ".{}") -> Iterator[tuple[str, Field, object]]:
    """(dotted path, field, value) for every field of the structure ``value``, depth first in
    declaration order: a part is yielded before its fields (those of the alternative it holds),
    a list of parts' items under ``path`` + ``index`` (``robot.end_effectors.0.frame``, the
    paths ``config.paths`` reads and sets; ``index="[{}]"`` gives the messages' form,
    ``robot.end_effectors[0].frame``). A value that is not what its field
    declares is yielded and not entered (the validator reports it): a consumer that raises on
    a field stops the walk before its parts."""
    for f in fields(type(value)):
        path, child = prefix + f.name, getattr(value, f.name)
        yield path, f, child
        if f.is_part and isinstance(child, f.alternatives):
            yield from walk(child, path + ".", index=index)
        elif f.item is not None and isinstance(child, list):
            for i, item in enumerate(child):
                if isinstance(item, f.item):
                    yield from walk(item, path + index.format(i) + ".", index=index)
