"""The documentation site builds strictly (no broken link, page or reference), and what it must
show is in the built HTML: every Scenario field with its bound and unit, every public name of
the API page's modules, the Drake systems' ports, every notebook and every study; the README is
a front door and no user page carries a date.

The site is built once (``mkdocs build --strict``, into a temporary folder) for the whole file.
Nothing here is skipped: without the docs dependencies (the ``test`` extra pulls them) the
imports below fail."""

from __future__ import annotations

import dataclasses
import html
import importlib
import importlib.util
import os
import re
import subprocess
import sys
import typing
from pathlib import Path

import mkdocs  # noqa: F401 - the docs extra, pulled by the test extra: fail, never skip
import numpy as np
import pytest
import yaml
from pydrake.systems.analysis import SimulatorConfig

from ffsat_drake.config import Scenario

ROOT = Path(__file__).resolve().parent.parent
DATE = re.compile(r"\b20\d\d-\d\d-\d\d\b")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    build = subprocess.run(
        [
            sys.executable,
            "-m",
            "mkdocs",
            "build",
            "--strict",
            "-f",
            str(ROOT / "mkdocs.yml"),
            "-d",
            str(out),
        ],  # fmt: skip
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={"NO_MKDOCS_2_WARNING": "1", **os.environ},
        timeout=600,  # does not hang
    )
    assert build.returncode == 0, build.stdout + build.stderr
    return out


def _text(page: Path) -> str:
    """A built page's text: tags removed, entities decoded, whitespace collapsed."""
    return " ".join(html.unescape(re.sub(r"<[^>]+>", " ", page.read_text())).split())


def _table_rows(page: Path) -> dict[str, list[str]]:
    """The built reference's rows by their first cell (the field's path; the alternatives of a
    tagged part share paths), as text."""
    rows: dict[str, list[str]] = {}
    for row in re.findall(r"<tr>(.*?)</tr>", page.read_text(), flags=re.S):
        cells = [" ".join(html.unescape(re.sub(r"<[^>]+>", "", c)).split())
                 for c in re.findall(r"<td[^>]*>(.*?)</td>", row, flags=re.S)]  # fmt: skip
        if cells:
            rows.setdefault(cells[0], []).append(" | ".join(cells))
    return rows


def _fields(cls, prefix=""):
    """(path, field) of every field under ``cls``: nested dataclasses, every alternative of a
    Union and a list's items (index 0) included; Drake's SimulatorConfig by its ``__fields__``."""
    for f in dataclasses.fields(cls):
        path = prefix + f.name
        yield path, f
        kinds = typing.get_args(f.type) if typing.get_origin(f.type) is typing.Union else ()
        if typing.get_origin(f.type) is list:
            (item,) = typing.get_args(f.type)
            if dataclasses.is_dataclass(item):
                yield from _fields(item, f"{path}.0.")
        for kind in kinds or ((f.type,) if dataclasses.is_dataclass(f.type) else ()):
            if dataclasses.is_dataclass(kind):  # not Payload.known's bool | str
                yield from _fields(kind, path + ".")


@pytest.mark.slow
def test_every_scenario_field_is_in_the_reference_with_its_bound_and_unit(site):
    rows = _table_rows(site / "reference" / "configuration" / "index.html")
    fields = list(_fields(Scenario))
    assert len(fields) > 60  # the walk found the nested parts and the alternatives
    for path, f in fields:
        assert path in rows, f"{path} is missing from the configuration reference"
        missing = [_missing(row, f) for row in rows[path]]
        assert [] in missing, (path, missing)
    for config_field in SimulatorConfig.__fields__:
        assert f"simulator_config.{config_field.name}" in rows


@pytest.mark.slow
def _missing(row: str, f: dataclasses.Field) -> list:
    """What of the field's metadata, default and docstring line the row lacks."""
    meta, missing = f.metadata, []
    bound = meta.get("bound", "")
    if f.type is float and bound and bound not in row:
        missing.append(bound)
    if f.type is int and bound == "seed" and str(2**32 - 1) not in row:
        missing.append("the largest seed")
    if meta.get("unit") and meta["unit"] not in row:
        missing.append(meta["unit"])
    missing += [choice for choice in meta.get("choices", ()) if repr(choice) not in row]
    if "length" in meta and f"{meta['length']} finite numbers" not in row:
        missing.append("length")
    default = f.default if f.default is not dataclasses.MISSING else None
    if isinstance(default, int | float) and not isinstance(default, bool):
        if str(default) not in row:
            missing.append(default)
    if not row.split(" | ")[-1]:
        missing.append("docstring line")
    return missing


def test_every_alternative_has_its_section(site):
    text = _text(site / "reference" / "configuration" / "index.html")
    for f in dataclasses.fields(Scenario):
        if typing.get_origin(f.type) is typing.Union:
            for kind in typing.get_args(f.type):
                assert f"{f.name}: !{kind.__name__}" in text


@pytest.mark.slow
def test_every_public_name_of_the_api_modules_is_rendered(site):
    page = (site / "reference" / "api" / "index.html").read_text()
    source = (ROOT / "docs" / "reference" / "api.md").read_text()
    modules = [m for m in re.findall(r"^::: (\S+)$", source, flags=re.M) if _is_module(m)]
    assert "ffsat_drake.simulation" in modules and "ffsat_drake.gjm" in modules
    for name in modules:
        module = importlib.import_module(name)
        assert hasattr(module, "__all__"), f"{name} does not say which names are public"
        for public in module.__all__:
            assert f'id="{name}.{public}"' in page, f"{name}.{public} is not rendered"
    for name in ("Scenario", "load_scenarios", "validate", "with_changes"):  # the config objects
        assert f'id="ffsat_drake.config.{name}"' in page


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        return False


@pytest.mark.slow
def test_the_drake_systems_show_their_ports(site):
    from ffsat_drake import baselines, io_decoupling, noise, sensors

    page = _text(site / "reference" / "api" / "index.html")
    systems = [io_decoupling.InputOutputDecouplingController, baselines._GjmController,
               noise.RandomNoise, sensors.JointEncoders, sensors.BaseSensor]  # fmt: skip
    for system in systems:
        block = system.__doc__.split(".. pydrake_system::")[1].split("\n\n")[1]
        spec = yaml.safe_load(block)
        for port in spec["input_ports"]:
            assert f"{port} ──►" in page, (system.__name__, port)
        for port in spec["output_ports"]:
            assert f"──► {port}" in page, (system.__name__, port)
    assert ".. pydrake_system::" not in page


@pytest.mark.slow
def test_every_notebook_and_study_has_its_page(site):
    for notebook in (ROOT / "notebooks").glob("*.ipynb"):
        assert (site / "notebooks" / notebook.stem / "index.html").is_file(), notebook.name
    studies = sorted(p.parent for p in (ROOT / "studies").glob("**/campaign.csv"))
    assert len(studies) >= 7
    for study in studies:
        rel = study.relative_to(ROOT)
        readme = (study / "README.md").read_text()
        assert "python -m ffsat_drake.sweep --campaign studies/" in readme, rel
        assert re.search(r"!\[[^\]]*\]\(fig_[^)]+\.png\)", readme), f"{rel}: no figure"
        assert "|---" in readme, f"{rel}: no table"
        assert (site / rel / "index.html").is_file(), rel


def test_the_readme_is_a_front_door():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert f"&& {ci}\n" in readme  # the README's test command is CI's
    assert "python -m ffsat_drake.run" in readme
    assert not DATE.search(readme) and "2-core" not in readme


@pytest.mark.parametrize("page", sorted((ROOT / "docs").glob("**/*.md")), ids=lambda p: p.name)
def test_no_user_page_carries_a_date_or_a_machine(page):
    text = page.read_text()
    assert not DATE.search(text), DATE.search(text)
    assert "2-core" not in text and "this machine" not in text


def test_the_reference_rows_come_from_the_field_metadata():
    """The generator reads the metadata: a field declared with another bound shows it."""
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        from config_reference import allowed
    finally:
        sys.path.pop(0)

    Probe = dataclasses.make_dataclass(  # real types (this file's annotations are strings)
        "Probe",
        [("a", float, dataclasses.field(default=1.0, metadata={"bound": "[0, 1)"})),
         ("b", np.ndarray, dataclasses.field(default=None, metadata={"gain": True, "new_key": 3}))],
    )  # fmt: skip

    a, b = dataclasses.fields(Probe)
    assert "[0, 1)" in allowed(a)
    assert "new_key: 3" in allowed(b)  # metadata the page does not know is shown, not dropped
