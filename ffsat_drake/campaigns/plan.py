"""What a campaign runs: its definition (:class:`Campaign`, a ``--campaign`` YAML file; read and
written by ``config.campaign``, re-exported here), and the plan — every :class:`Run` with its
seed, noise scale, gains and varied fields applied.

The overrides compose in one order: the campaign's law, compensation and duration first, then
the ``vary`` grid (any Scenario field by its dotted path, ``config.paths``; so ``vary:
{compensation.cutoff: ...}`` varies the cut-off of ``compensation: lowpass``), then the noise
scale (it multiplies a varied noise amplitude too), the Kp and Kd grids, and last the seeds.

Seeds: the k-th seed (k = 0 … N-1) of a scenario is ``base + SEED_STRIDE·k`` with ``base`` the
``--seed`` if given (then every scenario sees the same noise streams: common random numbers),
else the scenario's own seed (the paper's 1000 + id, so k = 0 is exactly the run of
``python -m ffsat_drake.run``, and scenarios 0-999 never share a seed).

A run is identified by :func:`run_key`, a hash of its full configuration (every Scenario field
but the description: noise, seed, gains, duration, integrator, …) and of its model's bytes, so
running the same campaign again resumes it and a changed configuration or model is a new run.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import itertools
import json
import math
import re
from collections.abc import Sequence

import numpy as np

from ffsat_drake.config import (
    LAWS,
    ConfigError,
    Scenario,
    law_name,
    load_scenarios,
    parse_value,
    scenario_to_dict,
    select,
    set_path,
    validate,
    with_changes,
    without_neutral,
)
from ffsat_drake.config.campaign import Campaign, campaign_yaml, load_campaign
from ffsat_drake.config.checks import validated_data
from ffsat_drake.config.schema import fields
from ffsat_drake.model_files import model_digest
from ffsat_drake.util import brief, is_finite, is_integer

SEED_STRIDE = 1000
"""Seed k of a scenario is base + SEED_STRIDE·k (see the module docstring)."""

MAX_RUNS = 100_000
"""The most runs one campaign may plan (seeds × grid points): the plan holds every run's
scenario in memory, and 1e5 runs of the paper's 100 s are months of a 2-core machine."""

#: Scenario fields a vary grid may not name, and why.
_NOT_VARIABLE = {
    "seed": "the seeds are --seeds N (and --seed BASE): seed k = BASE + 1000·k",
    "id": "id is not variable: it names the scenario (choose them with --scenarios)",
}


@dataclasses.dataclass(frozen=True)
class Run:
    """One planned run: its scenario (law, seed, gains, noise, duration and varied fields
    applied) and its labels (``kp``, ``kd``: the paper law's gains, "-" for a baseline law;
    ``varied``: (path, value) of its ``vary`` grid point, in the campaign's order)."""

    key: str
    scenario: Scenario
    seed_index: int
    scale: float
    kp: str
    kd: str
    varied: tuple[tuple[str, object], ...] = ()

    @property
    def law(self) -> str:
        return law_name(self.scenario.controller)

    @property
    def group(self) -> tuple:
        """The statistics group: (scenario id, law, scale, kp, kd, then the varied values)."""
        return (self.scenario.id, self.law, self.scale, self.kp, self.kd,
                *(value for _, value in self.varied))  # fmt: skip

    @property
    def point(self) -> dict:
        """The grid point's labels: law, scale, kp, kd and each varied path."""
        return {"law": self.law, "scale": self.scale, "kp": self.kp, "kd": self.kd,
                **dict(self.varied)}  # fmt: skip


def varied_paths(runs: Sequence[Run]) -> list[str]:
    """The paths a campaign varies (every run of a plan has the same), in its order."""
    return [path for path, _ in runs[0].varied] if runs else []


def seed_of(scenario: Scenario, k: int, base: int | None = None) -> int:
    """The k-th seed of ``scenario``: (``base`` or the scenario's own seed) + SEED_STRIDE·k."""
    return (scenario.seed if base is None else base) + SEED_STRIDE * k


def run_key(scenario: Scenario) -> str:
    """The identity of a run: a hash of its full configuration (every field but the
    description, which is only a label) and of its model's content: ``robot.model_file``
    stands there as the digest of the bytes of the model file and of every file it pulls in
    (``model_files.model_digest``), so editing the model or a mesh makes a new run and moving
    it does not; ``target.model_file`` too. A field added to ``Scenario`` later is left out
    while it holds its neutral value (``config.without_neutral``: its feature is off), so a
    campaign begun before it still resumes."""
    return _key(scenario_to_dict(scenario), scenario.robot.model_file)


def _key(data: dict, model_file: str) -> str:
    """:func:`run_key` of a scenario's plain data ``data`` (left as it is)."""
    data = without_neutral(data)
    data.pop("description", None)
    data["robot"] = {**data["robot"], "model_file": f"sha256:{model_digest(model_file)}"}
    target = data.get("target")  # present only with a target (neutral otherwise)
    if target and target.get("model_file"):  # its content too, not where it lies
        data["target"] = {**target, "model_file": f"sha256:{model_digest(target['model_file'])}"}
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _gain_label(controller, name: str) -> str:
    if not controller.takes_paper_gains:
        return "-"
    gain = np.asarray(getattr(controller, name), dtype=float)
    return repr(float(gain)) if gain.ndim == 0 else json.dumps(gain.tolist())


def _check_grid(name: str, values: Sequence[float], *, positive: bool) -> None:
    if not values:
        raise ConfigError(f"{name} needs at least one value")
    for value in values:
        if not is_finite(value) or value < 0 or (positive and value == 0):
            allowed = "finite numbers > 0" if positive else "finite numbers >= 0"
            raise ConfigError(f"{name} {brief(value)}: the values must be {allowed}")
    repeated = _repeated(values)
    if repeated:
        raise ConfigError(f"{name} lists {brief(repeated[0])} more than once")


def _repeated(values: Sequence) -> list:
    """The values listed more than once, sorted (a Counter: a grid may hold 1e5 values)."""
    return sorted(value for value, n in collections.Counter(values).items() if n > 1)


def _check_laws(laws: Sequence[str]) -> None:
    if not laws:
        raise ConfigError("--laws needs at least one law")
    for law in laws:
        if law not in LAWS:
            raise ConfigError(f"--laws {brief(law)}: each law must be one of {', '.join(LAWS)}")
    repeated = _repeated(laws)
    if repeated:
        raise ConfigError(f"--laws lists {brief(repeated[0])} more than once")


def _split_values(text: str) -> list[str]:
    """``text`` split at its commas outside brackets: ``0,[1, 2, 3]`` is ``0`` and
    ``[1, 2, 3]`` (a gain per task output is one value)."""
    values, depth, start = [], 0, 0
    for i, char in enumerate(text):
        depth += {"[": 1, "]": -1}.get(char, 0)
        if char == "," and depth == 0:
            values.append(text[start:i])
            start = i + 1
    return [*values, text[start:]]


def parse_vary(specs: Sequence[str]) -> dict[str, list[str]]:
    """The command line's ``--vary PATH=V1,V2,...`` options as a :attr:`Campaign.vary` mapping
    (the values still text: :func:`plan` parses them to each field's type)."""
    vary: dict[str, list[str]] = {}
    for spec in specs:
        path, sep, text = spec.partition("=")
        path, values = path.strip(), [v.strip() for v in _split_values(text)]
        if not sep or not path or not all(values):
            raise ConfigError(
                f"--vary {brief(spec)}: expected PATH=V1,V2,... "
                "(e.g. --vary measurement_delay=0,1,2)"
            )
        if path in vary:
            raise ConfigError(f"--vary {path} is given twice: list its values in one --vary")
        vary[path] = values
    return vary


def _point_label(point: Sequence[tuple[str, object]]) -> str:
    return ", ".join(f"{path} = {brief(value)}" for path, value in point)


def _label(value):
    """A varied value as its label: a gain per task output (a tuple) as its JSON list, as the
    ``kp`` and ``kd`` labels are; a scalar as it is."""
    return json.dumps(list(value)) if isinstance(value, tuple) else value


def _labels(values: tuple, grids: list) -> tuple:
    """A grid point's (path, label) pairs: a path with a list among its values is labelled by
    JSON text throughout (a column of one kind: the report sorts and draws it)."""
    point = []
    for (path, value), grid in zip(values, grids, strict=True):
        text = any(isinstance(v, tuple) for _, v in grid)
        point.append((path, json.dumps(value) if text and not isinstance(value, tuple)
                      else _label(value)))  # fmt: skip
    return tuple(point)


def _vary_points(base: Scenario, vary: dict[str, list] | None) -> list[tuple[Scenario, tuple]]:
    """(scenario, point) for each point of the ``vary`` grid over ``base`` (the paths' values
    multiplied, in order; ``point`` is its (path, value) pairs); without a grid, ``base`` as it
    is. Each value is parsed to its field's type here (a bad path or type is a one-line
    ConfigError); each run is validated once, by :func:`plan`."""
    if not vary:
        return [(base, ())]
    try:
        grids = []
        for path, values in vary.items():
            parsed = [parse_value(base, path, value) for value in values]
            repeated = _repeated(parsed)
            if repeated:
                raise ConfigError(f"{path} lists {brief(_label(repeated[0]))} more than once")
            grids.append([(path, value) for value in parsed])
        points = []
        for values in itertools.product(*grids):
            scenario = base
            for path, value in values:  # validated once, as a run (plan)
                scenario = set_path(scenario, path, value)
            points.append((scenario, _labels(values, grids)))
    except ConfigError as e:
        raise ConfigError(f"vary: {e}") from None
    return points


def _validated(scenario: Scenario, varied: tuple) -> Scenario:
    """``scenario`` (a run) validated, the one time; an error in a varied field says so."""
    try:
        return validate(scenario)
    except ConfigError as e:
        paths = {re.sub(r"\.(\d+)(?=\.|$)", r"[\1]", path) for path, _ in varied}
        raise ConfigError(f"vary: {e}" if e.key in paths else str(e)) from None


def _check_distinct(seen: dict, key: str, point: tuple, rest: tuple) -> None:
    """ConfigError if two points of the vary grid make the same run (with the same scale and
    gains): e.g. the description, which is not part of a run's identity."""
    before = seen.setdefault(key, (point, rest))
    if before[0] != point and before[1] == rest:
        raise ConfigError(
            f"vary: {_point_label(before[0])} and {_point_label(point)} are the same run of "
            f"scenario {rest[0]}: the field does not change it"
        )


def _check_run_count(campaign: Campaign, bases: Sequence[Scenario]) -> None:
    """ConfigError if ``campaign`` would plan more than :data:`MAX_RUNS` runs over ``bases``
    (its scenarios × laws): counted from the grids' sizes, before any run is made."""
    grid = math.prod(len(values) for values in (campaign.vary or {}).values())
    grid *= len(campaign.scale_noise)
    points = 0
    for base in bases:
        gains = base.controller.takes_paper_gains
        points += grid * math.prod(len(g) for g in (campaign.kp, campaign.kd) if g and gains)
    if campaign.seeds * points > MAX_RUNS:
        raise ConfigError(
            f"the campaign plans {campaign.seeds} seed(s) × {points} grid point(s) = "
            f"{campaign.seeds * points} runs; at most {MAX_RUNS} (fewer seeds, scenarios, laws "
            "or grid values)"
        )


def plan(campaign: Campaign) -> list[Run]:
    """Every run of ``campaign``, validated, seed-major (k = 0 for every scenario, law and grid
    point, then k = 1, …: an interrupted campaign has every group partly done). The overrides
    apply in the module docstring's order. Raises ConfigError."""
    if campaign.seeds is None:
        raise ConfigError("--seeds is required: the number of seeds per scenario (>= 1)")
    if not is_integer(campaign.seeds) or campaign.seeds < 1:
        raise ConfigError(f"--seeds must be a positive integer, got {brief(campaign.seeds)}")
    if campaign.seed is not None and campaign.seed < 0:
        raise ConfigError(f"--seed must be an integer >= 0, got {brief(campaign.seed)}")
    for path in campaign.vary or {}:
        if path in _NOT_VARIABLE:
            raise ConfigError(f"vary {path}: {_NOT_VARIABLE[path]}")
    bounds = {f.name: f.metadata.get("bound") for f in fields(Campaign)}  # ">= 0" or "> 0"
    for name, values in (("scale_noise", campaign.scale_noise), ("kp", campaign.kp),
                         ("kd", campaign.kd)):  # fmt: skip
        if values is not None:
            _check_grid(f"--{name.replace('_', '-')}", values, positive=bounds[name] == "> 0")
    scenarios = load_scenarios(campaign.config, robot=campaign.robot or "paper")
    chosen = select(scenarios, campaign.scenarios) if campaign.scenarios else select(scenarios)
    if campaign.laws is not None:
        _check_laws(campaign.laws)
    for name, values in (("kp", campaign.kp), ("kd", campaign.kd)):
        if values is not None and f"controller.{name}" in (campaign.vary or {}):
            raise ConfigError(f"--{name} and vary controller.{name} both set {name}: give one")
    bases = [
        with_changes(b, duration=campaign.duration, compensation=campaign.compensation, law=law)
        for b in chosen
        for law in campaign.laws or [None]
    ]
    _check_run_count(campaign, bases)
    points = [point for base in bases for point in _vary_points(base, campaign.vary)]
    runs, seen = [], {}
    for k in range(campaign.seeds):
        for base, varied in points:
            gains = base.controller.takes_paper_gains  # the grids are the paper law's
            for scale in campaign.scale_noise:
                for kp in (campaign.kp if gains else None) or [None]:
                    for kd in (campaign.kd if gains else None) or [None]:
                        scenario = with_changes(
                            base,
                            seed=seed_of(base, k, campaign.seed),
                            noise_scale=scale,
                            kp=kp,
                            kd=kd,
                        )
                        scenario = _validated(scenario, varied)
                        key = _key(validated_data(scenario), scenario.robot.model_file)
                        if k == 0 and varied:
                            _check_distinct(seen, key, varied, (base.id, scale, kp, kd))
                        runs.append(
                            Run(
                                key=key,
                                scenario=scenario,
                                seed_index=k,
                                scale=float(scale),
                                kp=_gain_label(scenario.controller, "kp"),
                                kd=_gain_label(scenario.controller, "kd"),
                                varied=varied,
                            )
                        )
    return runs


def single_runs(scenarios: Sequence[Scenario]) -> list[Run]:
    """``python -m ffsat_drake.run``'s plan: each scenario once, as it is (its own seed, noise
    scale 1), keyed by :func:`run_key` like every campaign's run."""
    return [
        Run(
            key=run_key(s),
            scenario=s,
            seed_index=0,
            scale=1.0,
            kp=_gain_label(s.controller, "kp"),
            kd=_gain_label(s.controller, "kd"),
        )
        for s in scenarios
    ]


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "Campaign",
    "Run",
    "load_campaign",
    "plan",
    "seed_of",
    "run_key",
    "parse_vary",
    "varied_paths",
    "campaign_yaml",
    "single_runs",
]
