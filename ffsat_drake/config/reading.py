"""Reading YAML text strictly: a key repeated in one mapping is an error (PyYAML keeps the last
silently), ``1e-4`` is a number (YAML 1.2), and a tag is kept as the ``_tag`` key of its mapping
(pydrake's raw form). Used for scenario and campaign files alike.

Bounded: a file over :data:`MAX_FILE_BYTES` is refused unread (at most that many bytes and one
more are read, so ``/dev/zero`` is refused too), and so is a document that expands to more than
:data:`MAX_NODES` nodes, an alias counting every time it is used ("billion laughs": nine
aliases of nine aliases of ... are a small file of 10**9 nodes).
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from ffsat_drake.config.checks import ConfigError
from ffsat_drake.util import brief

DEFAULTS_KEY = "defaults"

#: The largest scenario or campaign file read [bytes]: the shipped scenario files are 2-4 KB.
MAX_FILE_BYTES = 1024 * 1024
#: The most YAML nodes a document may expand to (an alias counting each time it is used): the
#: shipped files have 50-130; every later step (merging, checking, Drake's loader) walks them all.
MAX_NODES = 100_000


class _Loader(yaml.SafeLoader):
    """SafeLoader that rejects a key repeated in one mapping (PyYAML keeps the last silently),
    reads ``1e-4`` as a number (YAML 1.2), keeps a tag as the ``_tag`` key of its mapping
    (pydrake's raw form: ``!LowPass {cutoff: 1}`` -> ``{"_tag": "!LowPass", "cutoff": 1}``), and
    refuses a document that expands to more than :data:`MAX_NODES` nodes before building it."""

    def construct_document(self, node):
        _check_expanded_size(node)
        return super().construct_document(node)


class _Refused(yaml.YAMLError):
    """A document too large (expanded) or looping to be read: valid YAML, not a file of ours."""


def _children(node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [child for pair in node.value for child in pair]
    return []


def _check_expanded_size(root) -> None:
    """yaml.YAMLError unless the node graph under ``root`` (aliases are shared nodes) expands to
    at most MAX_NODES nodes, each shared node counted every time it is reached. Iterative, each
    node sized once: the cost is the graph's size, not the expansion's."""
    sizes: dict[int, int] = {}
    open_nodes: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        if children_done:
            open_nodes.discard(id(node))
            size = 1 + sum(sizes[id(child)] for child in _children(node))
            if size > MAX_NODES:
                raise _Refused(
                    f"expands to more than {MAX_NODES} nodes (an alias counts every time it is "
                    "used): too large for a scenario or campaign file"
                )
            sizes[id(node)] = size
        elif id(node) not in sizes:
            if id(node) in open_nodes:
                raise _Refused("has an alias inside the node it refers to (a loop)")
            open_nodes.add(id(node))
            stack.append((node, True))
            stack.extend((child, False) for child in _children(node) if id(child) not in sizes)


def _construct_strict_mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # `<<: *anchor` keys may be overridden by explicit keys.
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.setdefault(key, key_node.start_mark)
        except TypeError:
            continue  # Unhashable key: SafeLoader reports it below.
        if first is not key_node.start_mark:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"found the key {brief(key)} a second time (first at line {first.line + 1}); "
                "each key may appear once",
                key_node.start_mark,
            )
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


def _construct_tagged(loader, suffix, node):
    tag = "!" + suffix  # PyYAML passes what follows the "!" prefix
    if isinstance(node, yaml.ScalarNode) and node.value == "":
        return {"_tag": tag}  # `compensation: !NoCompensation` with nothing after it
    if not isinstance(node, yaml.MappingNode):
        raise yaml.constructor.ConstructorError(
            None, None, f"the tag {tag} must be followed by a mapping", node.start_mark
        )
    return {"_tag": tag, **_construct_strict_mapping(loader, node, deep=True)}


def _construct_int(loader, node):
    if len(node.value) > _MAX_INT_DIGITS:  # int() itself refuses it, as a ValueError
        raise yaml.constructor.ConstructorError(
            None, None, f"an integer of {len(node.value)} digits; at most {_MAX_INT_DIGITS}",
            node.start_mark,
        )  # fmt: skip
    return loader.construct_yaml_int(node)


_MAX_INT_DIGITS = 4300  # Python's int-from-text limit (sys.get_int_max_str_digits)
_Loader.add_constructor("tag:yaml.org,2002:int", _construct_int)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_strict_mapping)
_Loader.add_multi_constructor("!", _construct_tagged)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9]+(\.[0-9]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _describe_yaml_error(e: yaml.YAMLError) -> str:
    """PyYAML's message as one line with line/column numbers (1-based), without the echo of
    the source text."""
    if not isinstance(e, yaml.MarkedYAMLError):
        return " ".join(str(e).split())
    parts = []
    for what, mark in ((e.context, e.context_mark), (e.problem, e.problem_mark)):
        if what:
            where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
            parts.append(f"{what}{where}")
    return "; ".join(parts) or " ".join(str(e).split())


def read_yaml(path: Path, *, kind: str = "scenarios", keys: str | None = None) -> dict:
    """The mapping in a ``kind`` YAML file (scenarios, or a sweep's campaign), without its
    ``_``-prefixed keys (YAML anchors); ConfigError naming the file if it is missing, unreadable,
    not YAML or not a mapping (of ``keys``, as described to the user)."""
    if keys is None:
        keys = f"'{DEFAULTS_KEY}' and/or scenario_<id> keys to scenario fields"
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES:
            raise ConfigError(
                f"is larger than {MAX_FILE_BYTES} bytes (1 MiB), the most a {kind} file may be",
                file=path,
            )
        text = data.decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"no such file (expected a {kind} YAML file)", file=path) from None
    except IsADirectoryError:
        raise ConfigError(f"is a folder (expected a {kind} YAML file)", file=path) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read it: {e}", file=path) from None
    try:
        document = yaml.load(text, Loader=_Loader)
    except _Refused as e:
        raise ConfigError(str(e), file=path) from None
    except yaml.YAMLError as e:
        raise ConfigError(f"is not valid YAML: {_describe_yaml_error(e)}", file=path) from None
    except RecursionError:
        raise ConfigError("is nested too deeply to be read", file=path) from None
    if document is None:
        return {}
    if not isinstance(document, dict) or "_tag" in document:
        what = (
            f"tagged {document['_tag']}" if isinstance(document, dict) else type(document).__name__
        )
        raise ConfigError(
            f"the top level is {what} {brief(document)}; expected a plain mapping of {keys}",
            file=path,
        )
    return {k: v for k, v in document.items() if not (isinstance(k, str) and k.startswith("_"))}
