"""A Griffe extension (loaded by mkdocstrings, see ``mkdocs.yml``) that turns the package's
Sphinx-flavoured docstrings into what mkdocstrings renders:

- a ``.. pydrake_system::`` block (Drake's directive: the system's name and its ports in YAML)
  becomes a text diagram of the system with its input ports on the left and its output ports on
  the right, as Drake's own documentation draws it;
- a ``Fields:`` section (the configuration dataclasses) becomes Google style's ``Attributes:``;
- the roles ``:class:`X``` and ``:func:`X``` become code spans, ````x```` becomes ```x```;
- a unit in brackets (``[N m]``) stays text, not a Markdown reference to resolve.

Only the docstrings' text changes; the package is not imported or touched.
"""

from __future__ import annotations

import re
import textwrap

import griffe
import yaml

_DIRECTIVE = re.compile(r"^(?P<indent>[ \t]*)\.\. pydrake_system::[ \t]*\n", re.MULTILINE)
_BRACKETS = re.compile(r"\[([^\]\n]*)\](?![(\[:])")
_ROLE = re.compile(r":(?:class|func|meth|data|attr|mod|exc|obj):`~?([^`]+)`")


def port_diagram(name: str, inputs: list[str], outputs: list[str]) -> str:
    """The ports of a Drake system as a box, inputs on the left, outputs on the right."""
    width = max(len(name), 8) + 4
    left = max((len(p) for p in inputs), default=0)
    rows = max(len(inputs), len(outputs), 1)
    lines = [" " * (left + 4) + "┌" + "─" * width + "┐"]
    for i in range(rows):
        port_in = inputs[i] if i < len(inputs) else ""
        port_out = outputs[i] if i < len(outputs) else ""
        label = name if i == 0 else ""
        lines.append(
            (f"{port_in:>{left}} ──►" if port_in else " " * (left + 4))
            + ("┤" if port_in else "│")
            + f"  {label:<{width - 2}}"
            + ("├──► " + port_out if port_out else "│")
        )
    lines.append(" " * (left + 4) + "└" + "─" * width + "┘")
    return "\n".join(line.rstrip() for line in lines)


def _replace_directive(text: str) -> str:
    """Each ``.. pydrake_system::`` block (the directive and the indented YAML under it) as a
    fenced text block with the port diagram."""
    while match := _DIRECTIVE.search(text):
        indent = match["indent"]
        rest = text[match.end() :].split("\n")
        block = []
        for line in rest:
            if line.strip() and not line.startswith(indent + " "):
                break
            block.append(line)
        while block and not block[-1].strip():
            block.pop()
        spec = yaml.safe_load(textwrap.dedent("\n".join(block))) or {}
        diagram = port_diagram(
            str(spec.get("name", "")),
            [str(p) for p in spec.get("input_ports", [])],
            [str(p) for p in spec.get("output_ports", [])],
        )
        fenced = "\n".join(indent + line for line in ["```text", *diagram.split("\n"), "```"])
        text = text[: match.start()] + fenced + "\n" + "\n".join(rest[len(block) :])
    return text


def _escape_brackets(text: str) -> str:
    """``[x]`` as literal brackets outside code (fenced blocks and code spans)."""
    lines, fenced = [], False
    for line in text.split("\n"):
        if line.strip().startswith("```"):
            fenced = not fenced
        elif not fenced:
            parts = line.split("`")
            line = "`".join(
                p if i % 2 else _BRACKETS.sub(r"\\[\1\\]", p) for i, p in enumerate(parts)
            )
        lines.append(line)
    return "\n".join(lines)


def markdown_docstring(text: str) -> str:
    """A docstring of this package as mkdocstrings' Google-style parser wants it."""
    text = re.sub(r"^(\s*)Fields:\s*$", r"\1Attributes:", text, flags=re.MULTILINE)
    text = _ROLE.sub(r"`\1`", text)
    text = re.sub(r"``([^`]+)``", r"`\1`", text)
    return _escape_brackets(_replace_directive(text))


class PackageDocstrings(griffe.Extension):
    """Rewrites every object's docstring with :func:`markdown_docstring`."""

    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown_docstring(obj.docstring.value)
