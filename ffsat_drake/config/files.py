"""Scenario files: the paper's nine (Table 1, ``models/paper_scenarios.yaml``), a user's
``--config`` file over them, and plain-data round trips.

Format (the paper's file and a user's file alike)::

    defaults:                  # optional: applied to every scenario (the paper's too) first
      duration: 20.0
    scenario_3:                # a paper id: starts from the paper's scenario 3
      noise: {delta_u: 0.05}
    scenario_9:                # a new id: starts from the Scenario defaults (seed 1000 + 9)
      controller: !IoDecoupling {kp: 20.0, kd: [50.0, 50.0, 60.0]}
      compensation: !LowPass {cutoff: 300.0}

Every field not given keeps its value (nested parts field by field; a tag that names another
alternative starts that alternative from its defaults). Root keys starting with ``_`` are
ignored (room for YAML anchors, as in Drake). A relative ``robot.model_file`` is resolved
against the folder of the YAML file that names it.

Each scenario is read by one ``yaml_load_typed`` call, with the scenario it starts from as
``defaults``; before it, the raw data is walked against the types, so that a mistake names its
file, entry, key and value (and a key of the old flat form says where it moved).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load_typed

import ffsat_drake.config.schema as schema
from ffsat_drake.config.checks import ConfigError, validate
from ffsat_drake.config.raw import Hints, check_raw
from ffsat_drake.config.reading import DEFAULTS_KEY, read_yaml
from ffsat_drake.config.types import SEED_BASE, Scenario
from ffsat_drake.plant import models_dir
from ffsat_drake.util import MESSAGE_VALUE_CHARS, brief, clipped, is_integer

PAPER_SCENARIOS_FILE_NAME = "paper_scenarios.yaml"
#: The shipped robots (``--robot NAME``): name -> the scenarios file in ``models/`` that moves
#: the paper's nine onto it (None: the paper's robot itself).
ROBOTS = {
    "paper": None,
    "dual_arm": "dual_arm_scenarios.yaml",
    "redundant_7dof": "redundant_7dof_scenarios.yaml",
    "paper_wheels": "paper_wheels_scenarios.yaml",
    "paper_flying": "paper_flying_scenarios.yaml",
}
#: At most 12 digits (the largest id has 10): a longer one is refused before it becomes an int.
_KEY_PATTERN = re.compile(r"^scenario_([0-9]{1,12})$")

#: The keys of the flat scenario format (before the nested one) and where each went.
MOVED_KEYS = {
    "delta_q": "noise: {delta_q: ...}",
    "delta_v": "noise: {delta_v: ...}",
    "delta_u": "noise: {delta_u: ...}",
    "noise_period": "noise: {period: ...}",
    "kp": "controller: !IoDecoupling {kp: ...}",
    "kd": "controller: !IoDecoupling {kd: ...}",
    "control_period": "controller: !IoDecoupling {period: ...}",
    "max_condition_number": "controller: !IoDecoupling {max_condition_number: ...}",
    "lowpass_cutoff": "compensation: !LowPass {cutoff: ...}",
    "kalman_accel_std": "compensation: !Kalman {accel_std: ...}",
    "model_file": "robot: {model_file: ...}",
    "initial_joint_positions": "robot: {initial_joint_positions: {joint1: ..., ...}}",
    "trajectory": "robot: {end_effectors: [{frame: end_effector, trajectory: {...}}]}",
}
#: A string where the nested format has a mapping, and what to write instead.
_MOVED_VALUES = {
    "controller": "the mode moved: controller: !IoDecoupling {mode: %s}",
    "compensation": "write compensation: !NoCompensation {} (none), !LowPass {} or !Kalman {}",
}
#: A leaf whose form changed, and what to write instead.
_CHANGED_FORMS = {
    "robot.initial_joint_positions": "positions are given by joint name now: write "
    "initial_joint_positions: {joint1: 0.6, joint2: -1.0, joint3: -0.3}; joints not named start "
    "at 0",
}


#: What the strict check says of a key or value of the old forms.
_HINTS = Hints(moved_keys=MOVED_KEYS, moved_values=_MOVED_VALUES, changed_forms=_CHANGED_FORMS)


# ---------------------------------------------------------------------------------------------
# The raw data against the types.


def _current(base, checked: dict):
    """``base`` with each part whose alternative ``checked`` (normalised raw data) switches
    replaced by that alternative's defaults, recursively: what the next layer of raw data is
    checked against (its values are not loaded here; that is ``_load``'s one call)."""
    if not dataclasses.is_dataclass(base):
        return base
    changes = {}
    for f in schema.fields(type(base)):
        raw = checked.get(f.name)
        if not isinstance(raw, dict):
            continue
        part = getattr(base, f.name)
        tag = raw.get("_tag")
        if tag is not None and tag != schema.tag(type(part)):
            part = schema.tags(f.alternatives)[tag]()
        changes[f.name] = _current(part, raw)
    return dataclasses.replace(base, **changes) if changes else base


def _merged(base: dict, over: dict, kind=Scenario) -> dict:
    """Normalised raw ``over`` applied to normalised raw ``base``, part by part (a part with
    another tag replaces the one before; a list or a mapping of joints is replaced whole)."""
    result = dict(base)
    table = schema.field_map(kind)
    for key, value in over.items():
        old = result.get(key)
        f = table.get(key)
        if (
            isinstance(old, dict)
            and isinstance(value, dict)
            and value.get("_tag") == old.get("_tag")
            and f is not None
            and f.is_part
        ):
            tag = value.get("_tag")
            part = schema.tags(f.alternatives)[tag] if tag else f.alternatives[0]
            result[key] = _merged(old, value, part)
        else:
            result[key] = value
    return result


def _resolve_paths(mapping: dict, base_dir: Path | None) -> dict:
    """``robot.model_file`` and ``target.model_file`` resolved against ``base_dir``."""
    if base_dir is None:
        return mapping
    result = dict(mapping)
    for key in ("robot", "target"):
        part = mapping.get(key)
        model_file = part.get("model_file") if isinstance(part, dict) else None
        if isinstance(model_file, str) and model_file:
            resolved = str((base_dir / Path(model_file).expanduser()).resolve())
            result[key] = {**part, "model_file": resolved}
    return result


def _checked(base: Scenario, mapping, *, where: dict, base_dir: Path | None) -> dict:
    """Raw YAML ``mapping`` over ``base``, checked and normalised (``config.raw.check_raw``)."""
    if mapping is None:
        return {}
    if not isinstance(mapping, Mapping) or "_tag" in mapping:
        raise ConfigError(
            f"{brief(mapping)} is not a mapping of scenario fields", value=mapping, **where
        )
    checked = check_raw(
        _resolve_paths(dict(mapping), base_dir), base, prefix="", where=where, hints=_HINTS
    )
    robot = checked.get("robot")
    if (
        isinstance(robot, dict)
        and robot.get("model_file", base.robot.model_file) != base.robot.model_file
        and "initial_joint_positions" not in robot
    ):  # another model: its joints start at 0 unless named (not at the paper's angles)
        checked["robot"] = {**robot, "initial_joint_positions": {}}
    return checked


def _load(base: Scenario, checked: dict, *, where: dict) -> Scenario:
    """``base`` updated with the checked raw data by one ``yaml_load_typed`` call."""
    try:
        return yaml_load_typed(
            schema=Scenario, data=yaml_dump(checked), defaults=base, retain_map_defaults=False
        )
    except Exception as e:  # noqa: BLE001 - Drake reports a mismatch as RuntimeError, ValueError, …
        detail = clipped(" ".join(str(e).split()), 4 * MESSAGE_VALUE_CHARS)
        raise ConfigError(f"cannot be read as a scenario: {detail}", **where) from None


# ---------------------------------------------------------------------------------------------
# Files and plain data.


def _new_scenario(scenario_id: int) -> Scenario:
    return Scenario(id=scenario_id, seed=SEED_BASE + scenario_id)


def _entries(path: Path, document: dict) -> dict[int, tuple[str, dict]]:
    """id -> (key, raw mapping) of the scenario_<id> keys of a file's ``document``."""
    entries = {}
    for key, mapping in document.items():
        match = _KEY_PATTERN.match(key) if isinstance(key, str) else None
        if match is None:
            raise ConfigError(
                f"unknown top-level key {brief(key)}; allowed: '{DEFAULTS_KEY}', keys starting "
                "with '_' (ignored), or scenario_<id> with <id> an integer >= 0 (e.g. scenario_9, "
                "at most 12 digits)",
                file=path,
                key=key,
                value=mapping,
            )
        scenario_id = int(match.group(1))
        if scenario_id in entries:
            raise ConfigError(
                f"{brief(key)} and {brief(entries[scenario_id][0])} both define scenario id "
                f"{scenario_id}; each id may appear once",
                file=path,
                entry=key,
                key="id",
                value=scenario_id,
            )
        mapping = {} if mapping is None else mapping
        if not isinstance(mapping, Mapping) or "_tag" in mapping:
            raise ConfigError(
                f"{brief(mapping)} is not a mapping of scenario fields",
                file=path,
                entry=key,
                key=key,
                value=mapping,
            )
        mapping = dict(mapping)
        if "id" in mapping:
            given = mapping.pop("id")
            if given != scenario_id or not is_integer(given):
                raise ConfigError(
                    f"id = {brief(given)} does not match the key {brief(key)}; leave id out "
                    f"(the key sets it) or give {scenario_id}",
                    file=path,
                    entry=key,
                    key="id",
                    value=given,
                )
        entries[scenario_id] = (key, mapping)
    return entries


def _apply_file(path: Path, scenarios: dict[int, Scenario]) -> dict[int, Scenario]:
    """The scenarios of the YAML file at ``path`` applied over ``scenarios``."""
    document = read_yaml(path)
    defaults = document.pop(DEFAULTS_KEY, None)
    where = {"file": path, "entry": DEFAULTS_KEY}
    if defaults is not None:
        if not isinstance(defaults, Mapping) or "_tag" in defaults:
            raise ConfigError(
                f"{brief(defaults)} is not a mapping of scenario fields",
                key=DEFAULTS_KEY,
                value=defaults,
                **where,
            )
        if "id" in defaults:
            raise ConfigError(
                f"id = {brief(defaults['id'])} cannot be set in '{DEFAULTS_KEY}' (an id belongs to "
                "one scenario: use a scenario_<id> key)",
                key="id",
                value=defaults["id"],
                **where,
            )
        # Checked once on its own, so that a bad default is reported as such.
        checked = _checked(Scenario(), defaults, where=where, base_dir=path.parent)
        validate(_load(Scenario(), checked, where=where), **where)
    entries = _entries(path, document)
    result = {}
    for scenario_id in sorted(set(scenarios) | set(entries)):
        key, mapping = entries.get(scenario_id, (None, {}))
        entry = {"file": path, "entry": key}
        base = scenarios[scenario_id] if scenario_id in scenarios else _new_scenario(scenario_id)
        # The defaults over the base, then the entry over that: each checked against what it
        # applies to (an untagged part merges into the alternative in force there).
        first = _checked(base, defaults, where=where, base_dir=path.parent)
        then = _checked(_current(base, first), mapping, where=entry, base_dir=path.parent)
        scenario = _load(base, _merged(first, then), where=entry)
        result[scenario_id] = validate(scenario, **entry)
    return result


def paper_scenarios_file() -> Path:
    """``models/paper_scenarios.yaml``: Table 1 as data."""
    return models_dir() / PAPER_SCENARIOS_FILE_NAME


def robot_scenarios_file(robot: str) -> Path | None:
    """The scenarios file of the shipped robot ``robot`` (:data:`ROBOTS`); ConfigError for a
    name that is not one."""
    if robot not in ROBOTS:
        raise ConfigError(
            f"--robot {brief(robot)} is not a shipped robot; choose one of {', '.join(ROBOTS)}",
            key="robot",
            value=robot,
        )
    return None if ROBOTS[robot] is None else models_dir() / ROBOTS[robot]


def load_scenarios(
    config_file: str | Path | None = None, *, robot: str = "paper"
) -> dict[int, Scenario]:
    """The paper's nine scenarios (ids 0-8) on the shipped robot ``robot`` (:data:`ROBOTS`;
    its file applied over the paper's), extended or overridden by the user's YAML
    ``config_file`` if given; validated, ordered by id.

    In the user's file, ``scenario_<id>`` for a paper id starts from that paper scenario (so one
    changed field is enough); a new id starts from the Scenario defaults with seed 1000 + id. An
    optional ``defaults`` mapping is applied to every scenario first. See the module docstring
    for the format. ConfigError (naming the file, entry, key and value) on any mistake.
    """
    scenarios = _apply_file(paper_scenarios_file(), {})
    robot_file = robot_scenarios_file(robot)
    if robot_file is not None:
        scenarios = _apply_file(robot_file, scenarios)
    if config_file is not None:
        scenarios = _apply_file(Path(config_file).expanduser().absolute(), scenarios)
    return scenarios


def scenario_from_dict(data: Mapping, *, file=None) -> Scenario:
    """A validated Scenario from plain data (``scenario_to_dict`` output, e.g. read back from
    JSON); missing fields take the dataclass defaults (and seed 1000 + id). ConfigError if a key
    is unknown or a value invalid."""
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"a scenario must be a mapping of field names to values, got {brief(data)}", file=file
        )
    data = dict(data)
    scenario_id = data.pop("id", 0)
    entry = f"scenario_{scenario_id}"
    if not is_integer(scenario_id) or scenario_id < 0:
        raise ConfigError(
            f"id = {brief(scenario_id)}: must be an integer >= 0",
            file=file,
            key="id",
            value=scenario_id,
        )
    where = {"file": file, "entry": entry}
    base = _new_scenario(scenario_id)
    scenario = _load(base, _checked(base, data, where=where, base_dir=None), where=where)
    return validate(scenario, **where)


def dump_scenarios(scenarios: Mapping[int, Scenario] | Iterable[Scenario]) -> str:
    """The scenarios as YAML text in the format :func:`load_scenarios` reads (one complete
    ``scenario_<id>`` entry each), e.g. to save the effective configuration of a run."""
    items = scenarios.values() if isinstance(scenarios, Mapping) else scenarios
    return "".join(yaml_dump_typed(s, child_name=f"scenario_{s.id}") for s in items)


def select(scenarios: Mapping[int, Scenario], ids: Iterable[int] | None = None) -> list[Scenario]:
    """The scenarios with the given ids, in the order given (all, by id, when ``ids`` is None);
    ConfigError for an id that does not exist or is repeated."""
    if ids is None:
        return [scenarios[i] for i in sorted(scenarios)]
    chosen, seen = [], set()
    available = ", ".join(str(i) for i in sorted(scenarios))
    for i in ids:
        if not is_integer(i) or int(i) not in scenarios:
            raise ConfigError(
                f"no scenario with id {brief(i)}; available ids: {available}", key="id", value=i
            )
        if int(i) in seen:
            raise ConfigError(f"scenario id {brief(i)} is selected twice", key="id", value=i)
        seen.add(int(i))
        chosen.append(scenarios[int(i)])
    return chosen
