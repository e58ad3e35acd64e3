"""A campaign's definition (:class:`Campaign`: the fields of a ``--campaign`` YAML file) and its
file: read as a scenario file is (the strict check of the raw YAML against the dataclass,
``config.raw``, then one ``yaml_load_typed``), written back by :func:`campaign_yaml`.

What each field may hold is its metadata: ``allowed`` (the words of its messages), ``choices``,
``min_length``, ``bound``; ``one_or_list`` lets a file give a list of one as its one value
(``kp: 20``). The plan (``campaigns.plan``) checks the values against the scenarios.
"""

import dataclasses
import os
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump, yaml_load_typed

from ffsat_drake.config.checks import ConfigError
from ffsat_drake.config.controllers import LAWS
from ffsat_drake.config.files import ROBOTS
from ffsat_drake.config.raw import check_raw, fits
from ffsat_drake.config.reading import read_yaml
from ffsat_drake.config.schema import fields
from ffsat_drake.config.types import COMPENSATIONS
from ffsat_drake.util import brief

# No `from __future__ import annotations`: yaml_load_typed reads the field types.

#: A value a ``vary`` grid may list: a number, a string, a bool, or a list of numbers (a gain
#: per task output).
VaryValue = typing.Union[list[float], bool, int, float, str]  # noqa: UP007 (yaml_load_typed)


def _meta(allowed: str, **more) -> dict:
    return {"allowed": allowed, **more}


@dataclasses.dataclass
class Campaign:
    """What a campaign runs (the fields of a ``--campaign`` YAML file, all optional there).

    Fields:
        scenarios: scenario ids (None: every scenario, the paper's 0-8 and any from ``config``).
        seeds: the number of seeds per scenario and grid point (>= 1).
        seed: the base seed (None: each scenario's own seed).
        scale_noise: the noise scales: each multiplies delta_q, delta_v and delta_u.
        kp, kd: the gain grids (None: each scenario's own gains).
        duration: simulated time of every run [s] (None: each scenario's own).
        compensation: the noise compensation of every run (``Scenario.compensation``; None:
            each scenario's own).
        config: a scenarios YAML file (``run.py``'s ``--config``).
        robot: the shipped robot the scenarios run on (``--robot``; None: the paper's).
        laws: the control laws (``config.LAWS`` names), each run on every scenario (None: each
            scenario's own, the paper's io_decoupling by default). The gain grids apply to
            io_decoupling only.
        vary: dotted Scenario field path (``config.paths``) -> its values, as text or YAML
            scalars (a gain: a number or a list of one per task output), parsed to the field's
            type per scenario; several paths multiply as a grid (None: no grid). A grid point's
            values are part of its runs' group and columns.
    """

    scenarios: list[int] | None = dataclasses.field(
        default=None, metadata=_meta("a list of scenario ids", one_or_list=True, min_length=1)
    )
    seeds: int | None = dataclasses.field(
        default=None,
        metadata=_meta("the number of seeds per scenario (an integer >= 1)", bound=">= 1"),
    )
    seed: int | None = dataclasses.field(
        default=None, metadata=_meta("the base seed (an integer >= 0)", bound=">= 0")
    )
    scale_noise: list[float] = dataclasses.field(
        default_factory=lambda: [1.0],
        metadata=_meta(
            "a number or a list of numbers >= 0 (multiplies delta_q, delta_v, delta_u)",
            one_or_list=True, min_length=1, bound=">= 0",
        ),
    )  # fmt: skip
    kp: list[float] | None = dataclasses.field(
        default=None,
        metadata=_meta("a number or a list of numbers > 0 (the Kp grid)", one_or_list=True,
                       min_length=1, bound="> 0"),
    )  # fmt: skip
    kd: list[float] | None = dataclasses.field(
        default=None,
        metadata=_meta("a number or a list of numbers > 0 (the Kd grid)", one_or_list=True,
                       min_length=1, bound="> 0"),
    )  # fmt: skip
    duration: float | None = dataclasses.field(
        default=None, metadata=_meta("the simulated time of every run [s] (a number > 0)")
    )
    compensation: str | None = dataclasses.field(
        default=None,
        metadata=_meta("the noise compensation of every run (none, lowpass or kalman)",
                       choices=tuple(COMPENSATIONS)),
    )  # fmt: skip
    config: str | None = dataclasses.field(
        default=None,
        metadata=_meta("a scenarios YAML file, relative to the campaign file (as --config)",
                       min_length=1),
    )  # fmt: skip
    robot: str | None = dataclasses.field(
        default=None,
        metadata=_meta(f"a shipped robot, one of {', '.join(ROBOTS)} (as --robot)",
                       choices=tuple(ROBOTS)),
    )  # fmt: skip
    laws: list[str] | None = dataclasses.field(
        default=None,
        metadata=_meta(f"a list of control laws, each one of {', '.join(LAWS)}",
                       one_or_list=True, min_length=1, choices=tuple(LAWS)),
    )  # fmt: skip
    vary: dict[str, list[VaryValue]] | None = dataclasses.field(
        default=None,
        metadata=_meta(
            "a mapping of Scenario field paths (e.g. measurement_delay, noise.delta_v, "
            "joint_sensor.ticks_per_revolution) to lists of values: a grid over them (as "
            "--vary)",
            min_length=1,
        ),
    )


#: The keys of campaign YAML files, and what each holds (the fields' ``allowed``).
CAMPAIGN_KEYS = {f.name: f.metadata["allowed"] for f in fields(Campaign)}


def _one_or_list(document: dict) -> dict:
    """A file's values with a list of one given as its one value made that list (``kp: 20``,
    and each ``vary`` path's values); a value that is no item either is left for the check to
    report as the user wrote it."""
    result = dict(document)
    for f in fields(Campaign):
        value = result.get(f.name)
        if f.metadata.get("one_or_list") and f.name in result and not isinstance(value, list):
            if fits(typing.get_args(f.type)[0], value):
                result[f.name] = [value]
    vary = result.get("vary")
    if isinstance(vary, dict):
        result["vary"] = {k: v if isinstance(v, list) else [v] for k, v in vary.items()}
    return result


def _check_values(checked: dict, document: dict, *, where: dict) -> None:
    """The values' ``choices`` and ``min_length`` (their types are ``check_raw``'s), and a
    vary value's list not empty; a message shows the value as the file gives it."""
    for f in fields(Campaign):
        if f.name not in checked:
            continue
        value, meta = checked[f.name], f.metadata
        choices = meta.get("choices")
        items = value if isinstance(value, list) else [value]
        wrong = ("min_length" in meta and len(value) < meta["min_length"]) or (
            choices is not None and any(item not in choices for item in items)
        )
        if f.name == "vary":
            wrong = wrong or any(v == [] or [] in v for v in value.values())
        if wrong:
            shown = document[f.name]
            raise ConfigError(f"{f.name} = {brief(shown)}: must be {meta['allowed']}",
                              key=f.name, value=shown, **where)  # fmt: skip


def load_campaign(path: Path) -> Campaign:
    """A :class:`Campaign` from a YAML file; ConfigError (naming the file, key and value) on a
    mistake."""
    path = Path(path).expanduser().absolute()
    document = read_yaml(path, kind="campaign", keys=f"the keys {', '.join(CAMPAIGN_KEYS)}")
    where = {"file": path}
    checked = check_raw(_one_or_list(document), Campaign(), prefix="", where=where)
    _check_values(checked, document, where=where)
    campaign = yaml_load_typed(
        schema=Campaign, data=yaml_dump(checked), defaults=Campaign(), retain_map_defaults=False
    )
    if campaign.vary is not None:  # in the file's order (the typed load sorts a map's keys)
        campaign.vary = {key: campaign.vary[key] for key in checked["vary"]}
    if campaign.config is not None:
        campaign.config = str((path.parent / Path(campaign.config).expanduser()).resolve())
    return campaign


def campaign_yaml(campaign: Campaign, *, folder: Path | None = None) -> str:
    """The campaign as the YAML text :func:`load_campaign` reads, for a file in ``folder``: its
    ``config`` relative to that folder (so a campaign folder moved or shipped with its scenarios
    file still reads them; None: as it is)."""
    data = {k: v for k, v in dataclasses.asdict(campaign).items() if v is not None}
    if folder is not None and "config" in data:
        data["config"] = os.path.relpath(Path(data["config"]).resolve(), Path(folder).resolve())
    return "# the effective campaign: python -m ffsat_drake.sweep --campaign this_file\n" + (
        yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    )
