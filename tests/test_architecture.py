"""The package's imports point one way (docs/architecture.md): every module has a layer, imports
only from its own layer or below, no import cycle, and no module much over 500 lines."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import ffsat_drake

PACKAGE = Path(ffsat_drake.__file__).parent

#: Module (or package prefix) -> layer, lowest first: the table of docs/architecture.md.
LAYERS = {
    "ffsat_drake.util": 0,
    "ffsat_drake.plant": 1,
    "ffsat_drake.model_files": 1,
    "ffsat_drake.actuators": 1,
    "ffsat_drake.thrust_allocation": 1,
    "ffsat_drake.target": 1,
    "ffsat_drake.capture": 1,
    "ffsat_drake.detumble": 1,
    "ffsat_drake.tasks": 1,
    "ffsat_drake.decoupling_law": 1,
    "ffsat_drake.gjm": 1,
    "ffsat_drake.baselines": 1,
    "ffsat_drake.control": 1,
    "ffsat_drake.io_decoupling": 1,
    "ffsat_drake.noise": 1,
    "ffsat_drake.sensors": 1,
    "ffsat_drake.trajectory": 1,
    "ffsat_drake.estimators": 1,
    "ffsat_drake.identification": 1,
    "ffsat_drake.excitation": 1,
    "ffsat_drake.payload_model": 1,
    "ffsat_drake.loop_analysis": 1,
    "ffsat_drake.config": 2,
    "ffsat_drake.config.paths": 2,
    "ffsat_drake.config.schema": 2,
    "ffsat_drake.config.raw": 2,
    "ffsat_drake.config.campaign": 2,
    "ffsat_drake.builders": 3,
    "ffsat_drake.parts": 3,
    "ffsat_drake.capture_parts": 3,
    "ffsat_drake.detumble_parts": 3,
    "ffsat_drake.identification_parts": 3,
    "ffsat_drake.simulation": 3,
    "ffsat_drake.results": 4,
    "ffsat_drake.analysis": 5,
    "ffsat_drake.animation": 5,
    "ffsat_drake.campaigns": 6,
    "ffsat_drake.cli": 7,
    "ffsat_drake.run": 7,
    "ffsat_drake.sweep": 7,
    "ffsat_drake.workspace": 7,
    "ffsat_drake.extras": 8,
}
LAYER_NAMES = [
    "base",
    "systems",
    "configuration",
    "simulation",
    "results",
    "analysis",
    "campaigns",
    "CLI",
    "extras",
]
MAX_LINES = 520  # "about 500"


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, root: Path) -> set[str]:
    """The package's modules that ``path`` imports (at any depth: lazy imports count)."""
    name = root.name
    modules = {module_name(p, root) for p in root.rglob("*.py")}
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            targets = [f"{node.module}.{alias.name}" for alias in node.names]
            targets = [t if t in modules else node.module for t in targets]
        else:
            continue
        for target in targets:
            while target not in modules and "." in target:
                target = target.rsplit(".", 1)[0]
            if target.split(".")[0] == name and target != name:
                found.add(target)
    return found


def layer_of(module: str, layers: dict[str, int]) -> int | None:
    while module:
        if module in layers:
            return layers[module]
        module = module.rsplit(".", 1)[0] if "." in module else ""
    return None


def violations(root: Path, layers: dict[str, int]) -> list[str]:
    """Modules without a layer, imports that point up a layer, and import cycles."""
    graph = {
        module_name(p, root): imports_of(p, root)
        for p in sorted(root.rglob("*.py"))
        if module_name(p, root) != root.name
    }
    found = []
    for module, imported in graph.items():
        mine = layer_of(module, layers)
        if mine is None:
            found.append(f"{module} has no layer")
            continue
        for target in sorted(imported):
            theirs = layer_of(target, layers)
            if theirs is not None and theirs > mine:
                found.append(f"{module} (layer {mine}) imports {target} (layer {theirs})")
    # Cycles: a depth-first search for a back edge.
    state: dict[str, int] = {}

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for target in sorted(graph.get(module, ())):
            if state.get(target) == 1:
                cycle = path[path.index(target) :] + [target]
                found.append("import cycle: " + " -> ".join(cycle))
            elif target not in state:
                visit(target, [*path, target])
        state[module] = 2

    for module in graph:
        if module not in state:
            visit(module, [module])
    return found


def test_imports_point_down_the_layers_without_cycles():
    assert violations(PACKAGE, LAYERS) == []


def test_the_checker_finds_an_upward_import_and_a_cycle(tmp_path):
    root = tmp_path / "pkg"
    (root / "sub").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "sub" / "__init__.py").write_text("")
    (root / "low.py").write_text("from pkg import high\n")  # up a layer, and a cycle
    (root / "high.py").write_text("def f():\n    import pkg.low\n")
    (root / "sub" / "a.py").write_text("from pkg.sub import b\n")
    (root / "sub" / "b.py").write_text("import pkg.sub.a\n")
    (root / "stray.py").write_text("")
    found = violations(root, {"pkg.low": 0, "pkg.high": 1, "pkg.sub": 1})
    assert "pkg.low (layer 0) imports pkg.high (layer 1)" in found
    assert "pkg.stray has no layer" in found
    cycles = [f for f in found if f.startswith("import cycle")]
    assert any("pkg.low" in c and "pkg.high" in c for c in cycles)
    assert any("pkg.sub.a" in c and "pkg.sub.b" in c for c in cycles)


def test_the_architecture_document_lists_every_layer():
    text = (PACKAGE.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    for layer, name in enumerate(LAYER_NAMES):
        modules = [m.removeprefix("ffsat_drake.") for m, n in LAYERS.items() if n == layer]
        row = next((line for line in text.splitlines() if line.startswith(f"| {layer} |")), "")
        assert name in row, f"docs/architecture.md has no row for layer {layer} ({name})"
        for module in modules:
            assert f"`{module}" in row, f"docs/architecture.md: layer {layer} lacks {module}"


@pytest.mark.parametrize(
    "path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE))
)
def test_no_module_is_much_over_500_lines(path):
    lines = len(path.read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, f"{path.name} has {lines} lines"


def test_no_docstring_cites_a_file_outside_the_repository():
    for path in PACKAGE.rglob("*.py"):
        assert "DESIGN.md" not in path.read_text(encoding="utf-8"), path


#: The modules that own the scenario parts' alternatives: the systems each is built into
#: (``builders``) and the part that wires them (``parts``).
ALTERNATIVES_OWNERS = {"ffsat_drake.builders", "ffsat_drake.parts"}


def _alternative_names() -> set[str]:
    """The class names of every alternative of a Scenario field (the Unions' members)."""
    import dataclasses
    import typing

    from ffsat_drake.config import Scenario

    return {
        kind.__name__
        for f in dataclasses.fields(Scenario)
        for kind in typing.get_args(f.type)
        if isinstance(kind, type) and typing.get_origin(f.type) is typing.Union
    }


def test_only_the_parts_switch_on_a_configuration_alternative():
    """Behaviour that depends on which alternative a scenario holds lives with it: the
    dataclass declares it (``IoDecoupling.takes_paper_gains``, ``check``, ``LowPass.loop_cutoff``,
    ...) or the part that builds it switches (``builders``, ``parts``). Nowhere else does an
    ``isinstance`` name an alternative."""
    names = _alternative_names()
    assert {"IoDecoupling", "JointPd", "LowPass", "Kalman", "Encoder", "BaseNoise"} <= names
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = module_name(path, PACKAGE)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.Call) and getattr(node.func, "id", "") == "isinstance"):
                continue
            kinds = node.args[1]
            used = {n.id for n in ast.walk(kinds) if isinstance(n, ast.Name)} & names
            if used and module not in ALTERNATIVES_OWNERS:
                found.append(f"{module}:{node.lineno} {sorted(used)}")
    assert found == []
