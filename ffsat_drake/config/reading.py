"""Reading YAML text strictly: a key repeated in one mapping is an error (PyYAML keeps the last
silently), ``1e-4`` is a number (YAML 1.2), and a tag is kept as the ``_tag`` key of its mapping
(pydrake's raw form). Used for scenario and campaign files alike."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from ffsat_drake.config.checks import ConfigError

DEFAULTS_KEY = "defaults"


class _Loader(yaml.SafeLoader):
    """SafeLoader that rejects a key repeated in one mapping (PyYAML keeps the last silently),
    reads ``1e-4`` as a number (YAML 1.2), and keeps a tag as the ``_tag`` key of its mapping
    (pydrake's raw form: ``!LowPass {cutoff: 1}`` -> ``{"_tag": "!LowPass", "cutoff": 1}``)."""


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
                f"found the key {key!r} a second time (first at line {first.line + 1}); "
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
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"no such file (expected a {kind} YAML file)", file=path) from None
    except IsADirectoryError:
        raise ConfigError(f"is a folder (expected a {kind} YAML file)", file=path) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read it: {e}", file=path) from None
    try:
        document = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as e:
        raise ConfigError(f"is not valid YAML: {_describe_yaml_error(e)}", file=path) from None
    if document is None:
        return {}
    if not isinstance(document, dict) or "_tag" in document:
        what = (
            f"tagged {document['_tag']}" if isinstance(document, dict) else type(document).__name__
        )
        raise ConfigError(
            f"the top level is {what} {document!r}; expected a plain mapping of {keys}",
            file=path,
        )
    return {k: v for k, v in document.items() if not (isinstance(k, str) and k.startswith("_"))}
