"""The configuration reference, generated from the ``Scenario`` dataclasses: every field, nested
parts and tagged alternatives included, with its dotted path (the one ``--vary`` takes), type,
default, what the validator allows, unit and its line of the class's ``Fields:`` docstring.

What is allowed comes from the field metadata that ``ffsat_drake.config.checks`` reads (and,
for a float, from the validator's own table of bounds), so the page and the validator cannot
disagree. ``docs/hooks.py`` builds the page at every ``mkdocs build``; ``python
docs/config_reference.py`` prints it.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from ffsat_drake.config import Scenario, checks, schema

#: Drake's SimulatorConfig is a C++ type without docstrings per field: its lines here.
_SIMULATOR_FIELDS = {
    "integration_scheme": "the integrator (Drake's names)",
    "max_step_size": "the largest step [s]; the 1 ms control and noise ticks end steps anyway",
    "accuracy": "the error-controlled integrator's target accuracy",
    "use_error_control": "whether the step size follows the error estimate",
    "start_time": "the initial time [s]",
    "target_realtime_rate": "0: as fast as possible",
    "publish_every_time_step": "whether every step publishes (Drake's option)",
}
#: Metadata keys this page renders; any other key is shown as it is, so none goes unseen.
_KNOWN = {
    "bound", "unit", "choices", "length", "nonzero", "min_length", "gain", "file", "neutral",
    "min", "max", "unit_vectors",
}  # fmt: skip


@dataclass(frozen=True)
class Row:
    """One field of the reference."""

    path: str
    type: str
    default: str
    allowed: str
    unit: str
    description: str


def _docstring_fields(cls) -> dict[str, str]:
    """The entries of a class's ``Fields:`` docstring section, by field name (``kp, kd: ...``
    gives both names the entry), each joined into one line."""
    doc = cls.__doc__ or ""
    match = re.search(r"^\s*Fields:\s*$", doc, flags=re.MULTILINE)
    if not match:
        return {}
    entries: dict[str, str] = {}
    names: list[str] = []
    for line in doc[match.end() :].split("\n"):
        head = re.match(r"^ {8}([A-Za-z_][\w, ]*):(.*)$", line)
        if head:
            names = [n.strip() for n in head[1].split(",")]
            for name in names:
                entries[name] = head[2].strip()
        elif line.startswith(" " * 12) and names:
            for name in names:
                entries[name] += " " + line.strip()
        elif line.strip():
            break
    return entries


def _markdown(text: str) -> str:
    text = re.sub(r":(?:class|func|data|attr|meth):`~?([^`]+)`", r"`\1`", text)
    text = re.sub(r"``([^`]+)``", r"`\1`", text)
    parts = text.replace("|", "\\|").split("`")  # odd parts are code spans: < stays there
    return "`".join(p if i % 2 else p.replace("<", "&lt;") for i, p in enumerate(parts))


def _type_name(t) -> str:
    if t is np.ndarray:
        return "gain"
    args = typing.get_args(t)
    if args == (bool, str):  # Payload.known
        return "bool \\| str"
    if typing.get_origin(t) is typing.Union:
        return " \\| ".join(f"!{a.__name__}" for a in args)
    if args:
        return (
            str(t).replace("typing.", "").split(".")[-1]
            if "[" not in str(t)
            else (f"{typing.get_origin(t).__name__}[{', '.join(a.__name__ for a in args)}]")
        )
    return t.__name__


def _default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return ""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, SimulatorConfig):
        return "(below)"
    if dataclasses.is_dataclass(value):
        return f"`!{type(value).__name__}`" if typing.get_args(f.type) else "(below)"
    if isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
        return f"{len(value)} × (below)"
    return f"`{value!r}`" if isinstance(value, str) else f"`{value}`"


def allowed(f: dataclasses.Field) -> str:
    """What the validator accepts for a field, from its type and metadata."""
    meta, parts = f.metadata, []
    if f.type is float:
        parts.append(checks.allowed_number(meta))
    elif f.type is int:
        parts.append(checks.allowed_integer(meta))
    elif f.type is bool:
        parts.append("true or false")
    elif typing.get_args(f.type) == (bool, str):
        parts.append(f"true, false or {', '.join(map(repr, meta['choices']))}")
    elif f.type is str:
        choices = meta.get("choices")
        parts.append(f"one of {', '.join(map(repr, choices))}" if choices else "a string")
        if meta.get("file"):
            parts.append('"" or the path of an existing file')
    elif f.type == list[float]:
        parts.append(f"a list of {meta['length']} finite numbers")
        if meta.get("nonzero"):
            parts.append("not the zero vector")
    elif f.type == dict[str, float]:
        parts.append("a mapping of joint names to finite numbers")
    elif f.type == list[list[float]]:
        parts.append("a list of unit 3-vectors (norm 1 within 1e-6)")
    elif typing.get_origin(f.type) is list:
        parts.append(f"a list of at least {meta.get('min_length', 0)}")
    elif meta.get("gain") == "diagonal":
        parts.append("a finite number >= 0 or m of them (the diagonal, one per task output)")
    elif meta.get("gain"):
        parts.append("a scalar > 0, m values > 0 (a diagonal) or an m × m SPD matrix")
    elif typing.get_args(f.type):
        parts.append("one of the tags")
    else:
        parts.append("a mapping")
    if "neutral" in meta:
        parts.append(f"off at {meta['neutral']!r}".replace("'default'", "its default"))
    parts += [f"{k}: {v!r}" for k, v in meta.items() if k not in _KNOWN]
    return "; ".join(parts)


def _simulator_rows(prefix: str) -> list[Row]:
    config = Scenario().simulator_config
    rows = []
    for f in SimulatorConfig.__fields__:
        bound = checks._SIMULATOR_BOUNDS.get(f.name)
        if f.name == "integration_scheme":
            ok = "one of " + ", ".join(map(repr, GetIntegrationSchemes()))
        elif f.name == "start_time":
            ok = "0"
        elif bound is not None:
            ok = checks._BOUNDS[bound][1]
        else:
            ok = "true or false" if f.type is bool else "a finite number"
        value = getattr(config, f.name)
        rows.append(
            Row(
                prefix + f.name,
                f.type.__name__,
                f"`{value!r}`" if isinstance(value, str) else f"`{value}`",
                ok,
                "s" if f.name in ("max_step_size", "start_time") else "",
                _SIMULATOR_FIELDS[f.name],
            )
        )
    return rows


def _rows(cls, prefix: str, sections: list[tuple[str, str, list[Row]]]) -> list[Row]:
    """The rows of one dataclass (its scalar fields), appending a section per nested part and
    per tagged alternative to ``sections``."""
    lines, rows = _docstring_fields(cls), []
    for f in schema.fields(cls):
        path = prefix + f.name
        row = Row(
            path,
            _type_name(f.type),
            _default(f.declared),
            _markdown(allowed(f.declared)),
            f.metadata.get("unit", ""),
            _markdown(lines.get(f.name, "")),
        )
        rows.append(row)
        if f.type is SimulatorConfig:
            sections.append((path, "Drake's `SimulatorConfig`", _simulator_rows(path + ".")))
        elif f.item is not None:
            _section(f.item, f"{path}.0", f"{path}.0.", sections)
        elif f.tagged:
            default = type(f.default())
            for kind in f.alternatives:
                tag = f"!{kind.__name__}" + (" (default)" if kind is default else "")
                _section(kind, f"{path}: {tag}", path + ".", sections)
        elif f.is_part:
            _section(f.type, path, path + ".", sections)
    return rows


def _section(cls, title: str, prefix: str, sections: list) -> None:
    doc = (cls.__doc__ or "").strip().split("\n\n")[0]
    index = len(sections)
    sections.append(None)  # keeps a part before the parts nested in it
    sections[index] = (title, _markdown(" ".join(doc.split())), _rows(cls, prefix, sections))


def reference() -> list[tuple[str, str, list[Row]]]:
    """The reference's sections: (title, the class's summary, its rows), ``Scenario`` first."""
    sections: list = [None]
    sections[0] = ("Scenario", _markdown(" ".join(Scenario.__doc__.split("\n\n")[0].split())),
                   _rows(Scenario, "", sections))  # fmt: skip
    return sections


def reference_markdown() -> str:
    """The configuration reference page (Markdown)."""
    out = [
        "# Configuration reference",
        "",
        "Every field of a `Scenario`, generated from its dataclasses at each build of this site "
        "(`docs/config_reference.py`): the **path** is what `--vary PATH=...` and "
        "`config.get_path` take (a number indexes a list: `robot.end_effectors.0` is the first "
        "end effector); **allowed** is what the validator accepts, read from the same field "
        "metadata. A field of a tagged alternative exists only when the scenario has that "
        "alternative (`controller: !GjmRmrc {...}`). How to write a scenario file: "
        "[Configuring scenarios](../guide/configuration.md).",
        "",
    ]
    for title, summary, rows in reference():
        out += [f"## `{title}`", "", summary, ""]
        if not rows:
            out += ["No fields.", ""]
            continue
        out += ["| path | type | default | allowed | unit | description |", "|---" * 6 + "|"]
        for r in rows:
            cells = (f"`{r.path}`", r.type, r.default, r.allowed, r.unit, r.description)
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    print(reference_markdown())
