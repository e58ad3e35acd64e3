"""Scenarios: the one configuration type (:class:`Scenario`), the paper's nine (Table 1, in
``models/paper_scenarios.yaml``), user YAML overrides, validation and plain-data round trips.

Modelled on Drake's ``examples/hardware_sim/hardware_sim.py``: dataclasses loaded with
``pydrake.common.yaml.yaml_load_typed``.

YAML format (the paper's file and a user's ``--config`` file alike)::

    # optional: applied to every scenario (the paper's too), before the entries below
    defaults:
      duration: 20.0
      simulator_config:
        accuracy: 1.0e-6
    # one key per scenario, named scenario_<id>; the id comes from the key
    scenario_3:                # a paper id: starts from the paper's scenario 3
      delta_u: 0.05
    scenario_9:                # a new id: starts from the Scenario defaults (seed 1000 + 9)
      description: Kp = 20, large torque noise
      delta_u: 1.0e-2
      kp: 20.0
      kd: [50.0, 50.0, 60.0]

Every field not given keeps its value (nested ``trajectory`` and ``simulator_config`` field by
field). Root keys starting with ``_`` are ignored (room for YAML anchors, as in Drake). A
relative ``model_file`` is resolved against the folder of the YAML file that names it.

Numbers: write ``1.0e-4`` or ``1e-4`` (both load as floats here).
"""

import dataclasses
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from ffsat_drake import io_decoupling
from ffsat_drake.compensation import (
    COMPENSATIONS,
    DEFAULT_KALMAN_ACCEL_STD,
    DEFAULT_LOWPASS_CUTOFF,
    lowpass_is_stable,
)
from ffsat_drake.noise import MAX_SEED
from ffsat_drake.plant import models_dir

# No `from __future__ import annotations` here: yaml_load_typed reads the field types, which
# must be real types, not strings.

PAPER_SCENARIOS_FILE_NAME = "paper_scenarios.yaml"
CONTROLLER_MODES = ("sampled", "continuous")
SEED_BASE = 1000
"""A scenario without an explicit seed gets ``SEED_BASE + id`` (the paper's use the same rule)."""

_KEY_PATTERN = re.compile(r"^scenario_([0-9]+)$")
_DEFAULTS_KEY = "defaults"


class ConfigError(ValueError):
    """A user mistake in a scenario: its file (if any), its entry, the key, the offending value
    and what is allowed are in the message, and as attributes."""

    def __init__(self, message: str, *, file=None, entry=None, key=None, value=None):
        prefix = ", ".join(str(p) for p in (file, entry) if p is not None)
        super().__init__(f"{prefix}: {message}" if prefix else message)
        self.file = None if file is None else str(file)
        self.entry = entry
        self.key = key
        self.value = value


def default_simulator_config() -> SimulatorConfig:
    """The integrator settings every scenario starts from (the one place they are set):
    error-controlled RK3, accuracy 1e-8, max_step_size 2 ms, as fast as possible.

    The 1 ms ticks (control and noise) end every step, so steps are at most 1 ms. The cap sits
    above the tick on purpose: at exactly 1 ms, a tick that lies one rounding error beyond
    t + 1 ms gets a full 1 ms step and then a 2e-16 s "sliver" step (three more derivative
    evaluations, no progress) — 17 % of all steps of a sampled run (benchmarks/RESULTS.md).
    Accuracy against a reference run (accuracy 1e-12, steps <= 0.1 ms), sampled controller,
    100 s: end-effector position within 1.7e-11 m (scenarios 0 and 6), momentum drift 3.5e-11
    and COM drift 6.8e-11 (scenario 6) — the same as with the 1 ms cap (within 6e-13 m), at
    15 % fewer steps; continuous controller, 10 s: 1.5e-11 m, as before. A fixed-step RK3 at
    1 ms would do as well for the sampled controller (the torque is constant over each tick:
    2.0e-11 m) and cost 5 % less, but loses more than two orders of magnitude on the continuous
    law (2.6e-9 m, momentum drift 9e-9 in 10 s), so error control stays.
    """
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=2e-3,
        accuracy=1e-8,
        use_error_control=True,
        start_time=0.0,
        target_realtime_rate=0.0,
        publish_every_time_step=False,
    )


def _as_float_list(value):
    """Numbers -> a list of floats; anything else is returned unchanged (validate reports it)."""
    try:
        items = list(value)
    except TypeError:
        return value
    if all(_is_real(x) for x in items):
        return [float(x) for x in items]
    return value


def _is_real(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _normalise(obj) -> None:
    """Coerces ints to floats in float fields, sequences of numbers to list[float] and gains to
    float ndarrays (so ``dataclasses.replace(s, duration=5, kp=[1, 2, 3])`` is typed like a
    loaded value). Values that do not convert are left for validate() to report."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.type is float and _is_real(value):
            setattr(obj, f.name, float(value))
        elif f.type is int and isinstance(value, np.integer):
            setattr(obj, f.name, int(value))
        elif f.type == list[float]:
            setattr(obj, f.name, _as_float_list(value))
        elif f.type is np.ndarray:
            try:
                setattr(obj, f.name, np.array(value, dtype=float))
            except (TypeError, ValueError):
                pass


@dataclass
class CircleTrajectory:
    """The desired end-effector path (section 7), in world:
    y_d(t) = center + radius (cos(omega t), sin(omega t), 0).

    Fields:
        radius: r [m], >= 0 (0 = hold the point ``center``).
        omega: ω [rad/s], any finite value (negative turns clockwise); the paper's 0.03π.
        center: (d_x, d_y, d_z) [m].
    """

    radius: float = 0.5
    omega: float = 0.03 * math.pi
    center: list[float] = field(default_factory=lambda: [2.3, 0.1, 0.0])

    def __post_init__(self):
        _normalise(self)


@dataclass(eq=False)
class Scenario:
    """One simulation run, the configuration type every module uses. Defaults: the paper
    (section 7) and DESIGN.md; the noise bounds and seeds of the nine paper scenarios are in
    ``models/paper_scenarios.yaml``.

    Fields:
        id: scenario number (integer >= 0); the paper's are 0-8 (Table 1).
        description: a free-text label for tables and figures.
        delta_q: δ0, half-width of the uniform noise on each measured joint angle q_r [rad].
        delta_v: δ1, half-width of the uniform noise on each measured joint rate q̇_r [rad/s].
        delta_u: δu, half-width of the uniform noise on each applied joint torque [N m].
        seed: noise seed, integer in [0, 2**32 - 1] (``noise.seed_context``); a scenario
            loaded without one gets 1000 + id.
        duration: simulated time [s], > 0 (100 s: 1.5 laps of the circle).
        kp, kd: the PD gains of eq. (39) [1/s², 1/s]: a positive scalar (times the 3x3
            identity), a list of 3 positive numbers (a diagonal), or a 3x3 list of lists
            (symmetric positive definite). Stored as a float ``numpy.ndarray`` of shape (),
            (3,) or (3, 3) — the representation ``yaml_load_typed`` reads all three forms into
            (a ``Union`` cannot: it would take every YAML list as its first member type); use
            :func:`gain_matrix` for the 3x3 matrix. Paper: 10 and 50.
        controller: "sampled" (zero-order hold every ``control_period``, the default) or
            "continuous" (the paper's ideal law, evaluated at every integrator stage).
        control_period: sampled controller period [s], > 0 (1 ms).
        noise_period: period of a new noise draw [s], > 0 (1 ms).
        log_period: period of the logged samples [s], > 0 (10 ms).
        initial_joint_positions: (q1, q2, q3) at t = 0 [rad]; the default puts the end effector
            11 cm from y_d(0) = (2.8, 0.1, 0) m with cond(Ḡ) ~ 10. The base starts at rest at the
            origin with identity orientation and the joints at rest: zero momentum.
        trajectory: the desired circle (:class:`CircleTrajectory`).
        steady_fraction: the steady window is t >= steady_fraction * duration; in [0, 1).
        max_condition_number: the largest cond(Ḡ) the controller accepts (> 1); beyond it the
            run stops as a (dynamic) singularity.
        compensation: what sits between the noisy measurement and the controller
            (``ffsat_drake.compensation``): "none" (the paper), "lowpass" (a first-order
            low-pass filter on the measured state, joints and base alike) or "kalman" (a
            Kalman filter of the joint states driven by the commanded torque through the
            dynamics).
        lowpass_cutoff: the low-pass filter's cut-off ω_c [rad/s], > 0 and keeping the
            sampled loop stable with kp, kd (200 = 4 Kd: the fast closed-loop pair stays real).
        kalman_accel_std: the Kalman filter's model error σ_m of the predicted joint
            acceleration [rad/s²], > 0 (process noise added to the torque noise's share).
        model_file: SDFormat model file; "" = the paper's ``models/ffsat_3r.sdf``. A relative
            path in a YAML file is relative to that file's folder (stored resolved); one set in
            Python is relative to the working directory. validate() checks that it exists.
        simulator_config: Drake's ``SimulatorConfig`` (integrator, accuracy, max step size [s],
            error control, realtime rate, publish every step); start_time must stay 0.
    """

    id: int = 0
    description: str = ""
    delta_q: float = 0.0
    delta_v: float = 0.0
    delta_u: float = 0.0
    seed: int = SEED_BASE
    duration: float = 100.0
    kp: np.ndarray = field(default_factory=lambda: np.array(10.0))
    kd: np.ndarray = field(default_factory=lambda: np.array(50.0))
    controller: str = "sampled"
    control_period: float = 1e-3
    noise_period: float = 1e-3
    log_period: float = 1e-2
    initial_joint_positions: list[float] = field(default_factory=lambda: [0.6, -1.0, -0.3])
    trajectory: CircleTrajectory = field(default_factory=CircleTrajectory)
    steady_fraction: float = 0.6
    max_condition_number: float = 1e4
    compensation: str = "none"
    lowpass_cutoff: float = DEFAULT_LOWPASS_CUTOFF
    kalman_accel_std: float = DEFAULT_KALMAN_ACCEL_STD
    model_file: str = ""
    simulator_config: SimulatorConfig = field(default_factory=default_simulator_config)

    def __post_init__(self):
        _normalise(self)

    # Equal iff the plain data is equal (ndarray and SimulatorConfig have no usable ==).
    def __eq__(self, other):
        if not isinstance(other, Scenario):
            return NotImplemented
        return scenario_to_dict(self) == scenario_to_dict(other)

    __hash__ = None

    # SimulatorConfig does not pickle; a Scenario must (process pools send it to workers).
    def __getstate__(self):
        state = dict(self.__dict__)
        state["simulator_config"] = _plain(self.simulator_config)
        return state

    def __setstate__(self, state):
        state = dict(state)
        config = state["simulator_config"]
        if isinstance(config, Mapping):
            state["simulator_config"] = SimulatorConfig(**config)
        self.__dict__.update(state)


# ---------------------------------------------------------------------------------------------
# Plain data.


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, SimulatorConfig):
        return {f.name: _plain(getattr(value, f.name)) for f in SimulatorConfig.__fields__}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def scenario_to_dict(scenario: Scenario) -> dict:
    """The scenario as plain data (dicts, lists, str, int, float, bool): JSON- and YAML-ready,
    every field included, gains in the form given (scalar, list or list of lists).
    ``scenario_from_dict`` inverts it exactly."""
    return _plain(scenario)


def scenario_from_dict(data: Mapping, *, file=None) -> Scenario:
    """A validated Scenario from plain data (e.g. ``scenario_to_dict`` output read back from
    JSON); missing fields take the dataclass defaults (and seed 1000 + id). ConfigError if a key
    is unknown or a value invalid."""
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"a scenario must be a mapping of field names to values, got {data!r}", file=file
        )
    data = dict(data)
    scenario_id = data.pop("id", 0)
    entry = f"scenario_{scenario_id}"
    if isinstance(scenario_id, bool) or not isinstance(scenario_id, int) or scenario_id < 0:
        raise ConfigError(
            f"id = {scenario_id!r}: must be an integer >= 0", file=file, key="id", value=scenario_id
        )
    scenario = _new_scenario(scenario_id)
    scenario = _merge(scenario, data, file=file, entry=entry, base_dir=None)
    return validate(scenario, file=file, entry=entry)


def dump_scenarios(scenarios: Mapping[int, Scenario] | Iterable[Scenario]) -> str:
    """The scenarios as YAML text in the format :func:`load_scenarios` reads (one complete
    ``scenario_<id>`` entry each), e.g. to save the effective configuration of a run."""
    items = scenarios.values() if isinstance(scenarios, Mapping) else scenarios
    document = {}
    for scenario in items:
        data = scenario_to_dict(scenario)
        document[f"scenario_{data.pop('id')}"] = data
    return yaml.safe_dump(document, sort_keys=False, default_flow_style=None)


# ---------------------------------------------------------------------------------------------
# Validation.


def gain_matrix(value, *, key: str = "gain", file=None, entry=None) -> np.ndarray:
    """A gain (scalar, 3 diagonal entries, or 3x3 matrix) as its 3x3 symmetric positive-definite
    matrix; ConfigError (naming ``key``, ``file`` and ``entry``) if it is anything else. The
    check is the controller's own (:func:`ffsat_drake.io_decoupling.gain_matrix`)."""
    try:
        return io_decoupling.gain_matrix(value, name=key)
    except ValueError as e:
        shown = value.tolist() if isinstance(value, np.ndarray) else value
        raise ConfigError(str(e), file=file, entry=entry, key=key, value=shown) from None


def _check(ok, message, *, key, value, file, entry):
    if not ok:
        shown = value.tolist() if isinstance(value, np.ndarray) else value
        raise ConfigError(
            f"{key} = {shown!r}: {message}", file=file, entry=entry, key=key, value=shown
        )


def _finite(value) -> bool:
    return _is_real(value) and math.isfinite(value)


def _vector3(value) -> bool:
    return isinstance(value, list) and len(value) == 3 and all(_finite(x) for x in value)


def validate(scenario: Scenario, *, file=None, entry=None) -> Scenario:
    """Checks every field of ``scenario`` (the loaders, the CLI overrides and the workers all use
    this one function); returns it unchanged, or raises ConfigError naming the file (if given),
    the entry, the key, the value and what is allowed."""
    if not isinstance(scenario, Scenario):
        raise ConfigError(f"expected a Scenario, got {scenario!r}", file=file, entry=entry)
    s = scenario
    ctx = dict(file=file)
    _check(
        isinstance(s.id, int) and not isinstance(s.id, bool) and s.id >= 0,
        "must be an integer >= 0",
        key="id",
        value=s.id,
        entry=entry,
        **ctx,
    )
    ctx["entry"] = entry if entry is not None else f"scenario_{s.id}"

    def positive(key, unit):
        value = getattr(s, key)
        _check(
            _finite(value) and value > 0,
            f"must be a finite number > 0 [{unit}]",
            key=key,
            value=value,
            **ctx,
        )

    def non_negative(key, unit):
        value = getattr(s, key)
        _check(
            _finite(value) and value >= 0,
            f"must be a finite number >= 0 [{unit}]",
            key=key,
            value=value,
            **ctx,
        )

    _check(
        isinstance(s.description, str),
        "must be a string",
        key="description",
        value=s.description,
        **ctx,
    )
    non_negative("delta_q", "rad")
    non_negative("delta_v", "rad/s")
    non_negative("delta_u", "N m")
    _check(
        isinstance(s.seed, int) and not isinstance(s.seed, bool) and 0 <= s.seed <= MAX_SEED,
        f"must be an integer in [0, {MAX_SEED}]",
        key="seed",
        value=s.seed,
        **ctx,
    )
    positive("duration", "s")
    gain_matrix(s.kp, key="kp", **ctx)
    gain_matrix(s.kd, key="kd", **ctx)
    _check(
        s.controller in CONTROLLER_MODES,
        f"must be one of {', '.join(repr(m) for m in CONTROLLER_MODES)}",
        key="controller",
        value=s.controller,
        **ctx,
    )
    positive("control_period", "s")
    positive("noise_period", "s")
    positive("log_period", "s")
    _check(
        _vector3(s.initial_joint_positions),
        "must be a list of 3 finite numbers (q1, q2, q3) [rad]",
        key="initial_joint_positions",
        value=s.initial_joint_positions,
        **ctx,
    )
    trajectory = s.trajectory
    _check(
        isinstance(trajectory, CircleTrajectory),
        "must be a mapping with radius [m], omega [rad/s] and center [m]",
        key="trajectory",
        value=trajectory,
        **ctx,
    )
    _check(
        _finite(trajectory.radius) and trajectory.radius >= 0,
        "must be a finite number >= 0 [m]",
        key="trajectory.radius",
        value=trajectory.radius,
        **ctx,
    )
    _check(
        _finite(trajectory.omega),
        "must be a finite number [rad/s]",
        key="trajectory.omega",
        value=trajectory.omega,
        **ctx,
    )
    _check(
        _vector3(trajectory.center),
        "must be a list of 3 finite numbers (x, y, z) [m]",
        key="trajectory.center",
        value=trajectory.center,
        **ctx,
    )
    _check(
        _finite(s.steady_fraction) and 0 <= s.steady_fraction < 1,
        "must be a number in [0, 1) (the steady window is t >= steady_fraction * duration)",
        key="steady_fraction",
        value=s.steady_fraction,
        **ctx,
    )
    _check(
        _finite(s.max_condition_number) and s.max_condition_number > 1,
        "must be a finite number > 1",
        key="max_condition_number",
        value=s.max_condition_number,
        **ctx,
    )
    _check(
        s.compensation in COMPENSATIONS,
        f"must be one of {', '.join(repr(c) for c in COMPENSATIONS)}",
        key="compensation",
        value=s.compensation,
        **ctx,
    )
    positive("lowpass_cutoff", "rad/s")
    positive("kalman_accel_std", "rad/s²")
    _check(
        s.compensation != "lowpass"
        or lowpass_is_stable(cutoff=s.lowpass_cutoff, kp=s.kp, kd=s.kd, period=s.noise_period),
        f"makes the sampled loop with kp = {s.kp.tolist()}, kd = {s.kd.tolist()} unstable; "
        "raise it (the loop needs a cut-off well above Kp/Kd, see "
        "compensation.lowpass_loop_analysis)",
        key="lowpass_cutoff",
        value=s.lowpass_cutoff,
        **ctx,
    )
    _check(
        isinstance(s.model_file, str) and (s.model_file == "" or Path(s.model_file).is_file()),
        'must be "" (the paper\'s model) or the path of an existing SDFormat file',
        key="model_file",
        value=s.model_file,
        **ctx,
    )
    config = s.simulator_config
    _check(
        isinstance(config, SimulatorConfig),
        "must be a SimulatorConfig mapping",
        key="simulator_config",
        value=config,
        **ctx,
    )
    schemes = GetIntegrationSchemes()
    _check(
        config.integration_scheme in schemes,
        f"must be one of {', '.join(schemes)}",
        key="simulator_config.integration_scheme",
        value=config.integration_scheme,
        **ctx,
    )
    for key in ("max_step_size", "accuracy"):
        value = getattr(config, key)
        _check(
            _finite(value) and value > 0,
            "must be a finite number > 0",
            key=f"simulator_config.{key}",
            value=value,
            **ctx,
        )
    _check(
        _finite(config.target_realtime_rate) and config.target_realtime_rate >= 0,
        "must be a finite number >= 0 (0 = as fast as possible)",
        key="simulator_config.target_realtime_rate",
        value=config.target_realtime_rate,
        **ctx,
    )
    _check(
        config.start_time == 0,
        "must be 0 (every scenario starts at t = 0)",
        key="simulator_config.start_time",
        value=config.start_time,
        **ctx,
    )
    return scenario


# ---------------------------------------------------------------------------------------------
# YAML.


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects a key repeated in one mapping (PyYAML keeps the last silently)."""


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


_StrictLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_strict_mapping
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
        keys = f"'{_DEFAULTS_KEY}' and/or scenario_<id> keys to scenario fields"
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"no such file (expected a {kind} YAML file)", file=path) from None
    except IsADirectoryError:
        raise ConfigError(f"is a folder (expected a {kind} YAML file)", file=path) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read it: {e}", file=path) from None
    try:
        document = yaml.load(text, Loader=_StrictLoader)
    except yaml.YAMLError as e:
        raise ConfigError(f"is not valid YAML: {_describe_yaml_error(e)}", file=path) from None
    if document is None:
        return {}
    if not isinstance(document, dict):
        raise ConfigError(
            f"the top level is {type(document).__name__} {document!r}; expected a mapping of "
            f"{keys}",
            file=path,
        )
    return {k: v for k, v in document.items() if not (isinstance(k, str) and k.startswith("_"))}


def _field_schema(schema) -> dict:
    if dataclasses.is_dataclass(schema):
        return {f.name: f.type for f in dataclasses.fields(schema)}
    return {f.name: f.type for f in schema.__fields__}


def _check_keys(mapping: Mapping, schema, *, prefix: str, file, entry) -> None:
    """Unknown keys, recursively into nested dataclass / SimulatorConfig fields."""
    fields = _field_schema(schema)
    for key, value in mapping.items():
        if key not in fields:
            raise ConfigError(
                f"unknown key {prefix + str(key)!r} (value {value!r}); allowed keys: "
                f"{', '.join(fields)}",
                file=file,
                entry=entry,
                key=f"{prefix}{key}",
                value=value,
            )
        sub_schema = fields[key]
        if sub_schema is SimulatorConfig or dataclasses.is_dataclass(sub_schema):
            if not isinstance(value, Mapping):
                raise ConfigError(
                    f"{prefix}{key} = {value!r}: must be {_type_name(sub_schema)}",
                    file=file,
                    entry=entry,
                    key=f"{prefix}{key}",
                    value=value,
                )
            _check_keys(value, sub_schema, prefix=f"{prefix}{key}.", file=file, entry=entry)


_TYPE_NAMES = {
    float: "a number",
    int: "an integer",
    str: "a string",
    bool: "true or false",
    list[float]: "a list of numbers",
    np.ndarray: "a gain (a number, a list of 3 numbers, or a 3x3 list of lists of numbers)",
}


def _type_name(schema) -> str:
    if schema in _TYPE_NAMES:
        return _TYPE_NAMES[schema]
    return f"a mapping with keys {', '.join(_field_schema(schema))}"


def _merge(base: Scenario, mapping, *, file, entry, base_dir: Path | None) -> Scenario:
    """``base`` updated with the fields in the raw YAML ``mapping``, key by key through
    ``yaml_load_typed`` (so a type error names its key)."""
    if mapping is None:
        return base
    if not isinstance(mapping, Mapping):
        raise ConfigError(
            f"{mapping!r} is not a mapping of scenario fields",
            file=file,
            entry=entry,
            value=mapping,
        )
    _check_keys(mapping, Scenario, prefix="", file=file, entry=entry)
    mapping = dict(mapping)
    model_file = mapping.get("model_file")
    if isinstance(model_file, str) and model_file and base_dir is not None:
        mapping["model_file"] = str((base_dir / Path(model_file).expanduser()).resolve())
    result = base
    for key, fragment, schema, value in _leaves(mapping, Scenario):
        try:
            result = yaml_load_typed(
                schema=Scenario, data=yaml.safe_dump(fragment), defaults=result
            )
        except Exception as e:  # Drake reports type mismatches as RuntimeError/ValueError/...
            detail = " ".join(str(e).split())
            raise ConfigError(
                f"{key} = {value!r}: must be {_type_name(schema)} ({detail})",
                file=file,
                entry=entry,
                key=key,
                value=value,
            ) from None
    return result


def _leaves(mapping: Mapping, schema, prefix=""):
    """(dotted key, one-leaf YAML fragment, leaf type, leaf value) for every leaf of
    ``mapping`` (nested dataclass / SimulatorConfig fields one by one, so that an error names
    the innermost key and the other nested fields are kept)."""
    fields = _field_schema(schema)
    for key, value in mapping.items():
        sub_schema = fields[key]
        if sub_schema is SimulatorConfig or dataclasses.is_dataclass(sub_schema):
            for sub_key, fragment, leaf_schema, leaf in _leaves(value, sub_schema, f"{key}."):
                yield f"{prefix}{sub_key}", {key: fragment}, leaf_schema, leaf
        else:
            yield f"{prefix}{key}", {key: value}, sub_schema, value


def _new_scenario(scenario_id: int) -> Scenario:
    return Scenario(id=scenario_id, seed=SEED_BASE + scenario_id)


def _apply_file(path: Path, scenarios: dict[int, Scenario]) -> dict[int, Scenario]:
    """The scenarios of the YAML file at ``path`` applied over ``scenarios``."""
    document = read_yaml(path)
    defaults = document.pop(_DEFAULTS_KEY, None)
    base_dir = path.parent
    if defaults is not None:
        if not isinstance(defaults, Mapping):
            raise ConfigError(
                f"{defaults!r} is not a mapping of scenario fields",
                file=path,
                entry=_DEFAULTS_KEY,
                key=_DEFAULTS_KEY,
                value=defaults,
            )
        if "id" in defaults:
            raise ConfigError(
                f"id = {defaults['id']!r} cannot be set in '{_DEFAULTS_KEY}' (an id belongs to "
                "one scenario: use a scenario_<id> key)",
                file=path,
                entry=_DEFAULTS_KEY,
                key="id",
                value=defaults["id"],
            )
        # Checked once on its own, so that a bad default is reported as such.
        validate(
            _merge(Scenario(), defaults, file=path, entry=_DEFAULTS_KEY, base_dir=base_dir),
            file=path,
            entry=_DEFAULTS_KEY,
        )

    entries = {}  # id -> (key, mapping)
    for key, mapping in document.items():
        match = _KEY_PATTERN.match(key) if isinstance(key, str) else None
        if match is None:
            raise ConfigError(
                f"unknown top-level key {key!r}; allowed: '{_DEFAULTS_KEY}', keys starting "
                "with '_' (ignored), or scenario_<id> with <id> an integer >= 0 (e.g. scenario_9)",
                file=path,
                key=key,
                value=mapping,
            )
        scenario_id = int(match.group(1))
        if scenario_id in entries:
            raise ConfigError(
                f"{key!r} and {entries[scenario_id][0]!r} both define scenario id {scenario_id}; "
                "each id may appear once",
                file=path,
                entry=key,
                key="id",
                value=scenario_id,
            )
        mapping = {} if mapping is None else mapping
        if not isinstance(mapping, Mapping):
            raise ConfigError(
                f"{mapping!r} is not a mapping of scenario fields",
                file=path,
                entry=key,
                key=key,
                value=mapping,
            )
        mapping = dict(mapping)
        if "id" in mapping:
            given = mapping.pop("id")
            if given != scenario_id or isinstance(given, bool) or not isinstance(given, int):
                raise ConfigError(
                    f"id = {given!r} does not match the key {key!r}; leave id out (the key "
                    f"sets it) or give {scenario_id}",
                    file=path,
                    entry=key,
                    key="id",
                    value=given,
                )
        entries[scenario_id] = (key, mapping)

    result = {}
    for scenario_id in sorted(set(scenarios) | set(entries)):
        key, mapping = entries.get(scenario_id, (None, None))
        if scenario_id in scenarios:
            scenario, origin = scenarios[scenario_id], key
        else:
            scenario, origin = _new_scenario(scenario_id), key
        scenario = _merge(scenario, defaults, file=path, entry=_DEFAULTS_KEY, base_dir=base_dir)
        scenario = _merge(scenario, mapping, file=path, entry=origin, base_dir=base_dir)
        result[scenario_id] = validate(scenario, file=path, entry=origin)
    return result


def paper_scenarios_file() -> Path:
    """``models/paper_scenarios.yaml``: Table 1 as data."""
    return models_dir() / PAPER_SCENARIOS_FILE_NAME


def load_scenarios(config_file: str | Path | None = None) -> dict[int, Scenario]:
    """The paper's nine scenarios (ids 0-8), extended or overridden by the user's YAML
    ``config_file`` if given; validated, ordered by id.

    In the user's file, ``scenario_<id>`` for a paper id starts from that paper scenario (so one
    changed field is enough); a new id starts from the Scenario defaults with seed 1000 + id. An
    optional ``defaults`` mapping is applied to every scenario first. See the module docstring
    for the format. ConfigError (naming the file, entry, key and value) on any mistake.
    """
    scenarios = _apply_file(paper_scenarios_file(), {})
    if config_file is not None:
        scenarios = _apply_file(Path(config_file).expanduser().absolute(), scenarios)
    return scenarios


def select(scenarios: Mapping[int, Scenario], ids: Iterable[int] | None = None) -> list[Scenario]:
    """The scenarios with the given ids, in the order given (all, by id, when ``ids`` is None);
    ConfigError for an id that does not exist or is repeated."""
    if ids is None:
        return [scenarios[i] for i in sorted(scenarios)]
    chosen, seen = [], set()
    available = ", ".join(str(i) for i in sorted(scenarios))
    for i in ids:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or int(i) not in scenarios:
            raise ConfigError(
                f"no scenario with id {i!r}; available ids: {available}", key="id", value=i
            )
        if int(i) in seen:
            raise ConfigError(f"scenario id {i!r} is selected twice", key="id", value=i)
        seen.add(int(i))
        chosen.append(scenarios[int(i)])
    return chosen
