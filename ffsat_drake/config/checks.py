"""The one validator of a :class:`~ffsat_drake.config.types.Scenario`, driven by the field types
and the bounds declared with them, plus the few checks that relate several fields.
"""

from __future__ import annotations

import math
import typing
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from ffsat_drake import control
from ffsat_drake.config.capture import check_capture
from ffsat_drake.config.fields import shown
from ffsat_drake.config.free_flying import thrust_rows
from ffsat_drake.config.identification import IDENTIFIED
from ffsat_drake.config.schema import Field, field_map, fields, walk
from ffsat_drake.config.types import Scenario, scenario_to_dict
from ffsat_drake.noise import MAX_SEED
from ffsat_drake.tasks import num_outputs
from ffsat_drake.util import MESSAGE_VALUE_CHARS, brief, is_finite, is_integer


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


#: bound -> (test, what is allowed).
_BOUNDS = {
    "": (lambda x: True, "a finite number"),
    "> 0": (lambda x: x > 0, "a finite number > 0"),
    ">= 0": (lambda x: x >= 0, "a finite number >= 0"),
    "> 1": (lambda x: x > 1, "a finite number > 1"),
    "> -1": (lambda x: x > -1, "a finite number > -1"),
    "[0, 1)": (lambda x: 0 <= x < 1, "a number in [0, 1)"),
}

#: The most ticks of one sampled part in a run (duration / period): the controller, the noise
#: draws, the integrator's largest step, a JointPd path's resolution. Each tick ends an
#: integrator step: the paper's 100 s at 1 ms are 1e5 ticks (1-6 min on a 2-core machine), so
#: 1e7 ticks (100 times as many) are hours: the longest run this bound lets start.
MAX_TICKS = 10**7
#: The most logged samples in a run (duration / log_period): a sample holds ~50 numbers of the
#: paper's robot (more for larger ones), so 1e6 of them are ~0.4 GB per run (the paper's 1e4).
MAX_LOG_SAMPLES = 10**6

#: SimulatorConfig's fields (a C++ type: no dataclass metadata) -> bound.
_SIMULATOR_BOUNDS = {"max_step_size": "> 0", "accuracy": "> 0", "target_realtime_rate": ">= 0"}


def _fail(message: str, *, key: str, value, where: dict, quoted: str | None = None):
    value = shown(value)
    quoted = brief(value) if quoted is None else quoted
    raise ConfigError(f"{key} = {quoted}: {message}", key=key, value=value, **where)


def _limits(meta) -> str:
    """The ``min`` and ``max`` of a field's metadata in words ("" if it has neither)."""
    words = [
        f"{word} {meta[name]:g}" for name, word in (("min", ">="), ("max", "<=")) if name in meta
    ]
    return " and ".join(words)


def allowed_number(meta) -> str:
    """What a float field with this metadata may hold, in words (its unit aside): the
    validator's messages and the configuration reference (``docs/config_reference.py``) both
    say it so."""
    limits = _limits(meta)
    return _BOUNDS[meta.get("bound", "")][1] + (f" and {limits}" if limits else "")


def _integer_range(meta) -> tuple[int, int | None]:
    bound = meta.get("bound", "")
    low = {"seed": 0, "> 0": 1}.get(bound, 0)
    return low, MAX_SEED if bound == "seed" else meta.get("max")


def allowed_integer(meta) -> str:
    """What an int field with this metadata may hold, in words (as :func:`allowed_number`)."""
    low, high = _integer_range(meta)
    if meta.get("bound") == "seed":
        return f"an integer in [0, {MAX_SEED}]"
    return f"an integer >= {low}" + (f" and <= {high}" if high is not None else "")


def _check_number(value, meta, *, key: str, where: dict) -> None:
    """A float field's value against its metadata: ``bound``, then ``min`` and ``max``."""
    test, allowed = _BOUNDS[meta.get("bound", "")]
    unit = meta.get("unit", "")
    low, high = meta.get("min", -math.inf), meta.get("max", math.inf)
    if not (is_finite(value) and test(value) and low <= value <= high):
        limits = _limits(meta)
        _fail(
            f"must be {allowed}"
            + (f" [{unit}]" if unit else "")
            + (f" and {limits}" if limits else ""),
            key=key,
            value=value,
            where=where,
        )


def _check_field(f: Field, value, *, key: str, where: dict, m: int = 3) -> None:
    """Checks one field's value against its type and metadata (a part: that it is one of its
    alternatives; :func:`_check_tree` walks into it); ``m`` is the number of task outputs (the
    size of a gain)."""
    meta = f.metadata
    if f.type is float:
        _check_number(value, meta, key=key, where=where)
    elif f.type is int:
        low, high = _integer_range(meta)
        if not (is_integer(value) and value >= low and (high is None or value <= high)):
            _fail(f"must be {allowed_integer(meta)}", key=key, value=value, where=where)
    elif f.type is bool:
        if not isinstance(value, bool):
            _fail("must be true or false", key=key, value=value, where=where)
    elif typing.get_args(f.type) == (bool, str):  # true, false or one of its choices
        if not (isinstance(value, bool) or value in meta["choices"]):
            words = ", ".join(map(repr, meta["choices"]))
            _fail(f"must be true, false or {words}", key=key, value=value, where=where)
    elif f.type is str:
        choices = meta.get("choices")
        if not isinstance(value, str) or (choices and value not in choices):
            allowed = f"one of {', '.join(map(repr, choices))}" if choices else "a string"
            _fail(f"must be {allowed}", key=key, value=value, where=where)
        if meta.get("file") and value and not Path(value).is_file():
            # A path's end names the file: a long one is quoted by its last characters.
            tail = value if len(value) <= MESSAGE_VALUE_CHARS else "…" + value[-60:]
            _fail('must be "" (the default) or the path of an existing file', key=key,
                  value=value, where=where, quoted=repr(tail))  # fmt: skip
    elif f.type == list[float]:
        length = meta["length"]
        if not (isinstance(value, list) and len(value) == length and all(map(is_finite, value))):
            unit = f" [{meta['unit']}]" if "unit" in meta else ""
            _fail(f"must be a list of {length} finite numbers{unit}", key=key, value=value,
                  where=where)  # fmt: skip
        if meta.get("nonzero") and not any(value):
            _fail("must not be the zero vector", key=key, value=value, where=where)
    elif f.type == list[list[float]]:
        ok = isinstance(value, list) and all(
            isinstance(v, list) and len(v) == 3 and all(map(is_finite, v)) for v in value
        )
        if not ok or (meta.get("unit_vectors") and value and not _unit_rows(value)):
            _fail("must be a list of unit 3-vectors (norm 1 within 1e-6)", key=key, value=value,
                  where=where)  # fmt: skip
    elif f.type == dict[str, float]:
        if not (isinstance(value, dict) and all(isinstance(k, str) for k in value)):
            _fail("must be a mapping of joint names to numbers", key=key, value=value,
                  where=where)  # fmt: skip
        for name, number in value.items():
            _check_number(number, meta, key=f"{key}.{name}", where=where)
    elif f.item is not None:
        if not isinstance(value, list) or len(value) < meta.get("min_length", 0):
            _fail(f"must be a list of at least {meta.get('min_length', 0)} mapping(s) of "
                  f"{', '.join(x.name for x in fields(f.item))}", key=key, value=value,
                  where=where)  # fmt: skip
        for i, item in enumerate(value):
            if not isinstance(item, f.item):
                _fail(f"must be a mapping of {f.item.__name__} fields", key=f"{key}[{i}]",
                      value=item, where=where)  # fmt: skip
    elif meta.get("gain") == "diagonal":
        _check_diagonal_gain(value, meta, key=key, where=where, m=m)
    elif meta.get("gain"):
        try:
            control.gain_matrix(value, name=key, size=m)
        except ValueError as e:
            raise ConfigError(str(e), key=key, value=shown(value), **where) from None
    elif f.type is SimulatorConfig:
        _check_simulator_config(value, key=key, where=where)
    elif not isinstance(value, f.alternatives):
        names = " or ".join(f"!{t.__name__}" for t in f.alternatives)
        _fail(f"must be {names}", key=key, value=value, where=where)


def _check_diagonal_gain(value, meta, *, key: str, where: dict, m: int) -> None:
    """A per-output gain such as ``controller.ki``: a number within the field's bound, or a
    list of ``m`` of them (one per task output; the diagonal of the gain matrix)."""
    test, allowed = _BOUNDS[meta.get("bound", "")]
    numeric = isinstance(value, np.ndarray) and value.dtype.kind == "f"
    array = value if numeric else np.empty((0, 0))
    ok = array.shape in ((), (m,)) and all(is_finite(float(x)) and test(x) for x in array.flat)
    if not ok:
        unit = f" [{meta['unit']}]" if meta.get("unit") else ""
        _fail(f"must be {allowed}{unit} or a list of {m} of them (one per task output)",
              key=key, value=value, where=where)  # fmt: skip


def _unit_rows(rows: list) -> bool:
    return bool(np.all(np.abs(np.linalg.norm(np.asarray(rows, dtype=float), axis=1) - 1) <= 1e-6))


def _check_tree(obj, *, prefix: str, where: dict, m: int = 3) -> None:
    """Every field under ``obj`` (``schema.walk``: a part's own check before its fields)."""
    for key, f, value in walk(obj, prefix, index="[{}]"):
        _check_field(f, value, key=key, where=where, m=m)


def _check_simulator_config(config, *, key: str, where: dict) -> None:
    if not isinstance(config, SimulatorConfig):
        _fail("must be a SimulatorConfig mapping", key=key, value=config, where=where)
    schemes = GetIntegrationSchemes()
    if config.integration_scheme not in schemes:
        _fail(f"must be one of {', '.join(schemes)}", key=f"{key}.integration_scheme",
              value=config.integration_scheme, where=where)  # fmt: skip
    for name, bound in _SIMULATOR_BOUNDS.items():
        _check_number(getattr(config, name), {"bound": bound}, key=f"{key}.{name}", where=where)
    if config.start_time != 0:
        _fail("must be 0 (every scenario starts at t = 0)", key=f"{key}.start_time",
              value=config.start_time, where=where)  # fmt: skip


def validate(scenario: Scenario, *, file=None, entry=None) -> Scenario:
    """Checks every field of ``scenario``; returns it unchanged, or raises ConfigError naming
    the file (if given), the entry, the key, the value and what is allowed.

    Called once, where a scenario is made: from a file (``config.files``), from ``--vary``
    paths (``config.paths.with_paths``), from the command line's changes (``run``, and
    ``campaigns.plan.plan`` for every run it plans). It records what it passed
    (:func:`is_validated`), so that ``simulation.simulate`` validates only a scenario that was
    not (built in Python, or changed since)."""
    if not isinstance(scenario, Scenario):
        raise ConfigError(f"expected a Scenario, got {brief(scenario)}", file=file, entry=entry)
    where = {"file": file, "entry": entry}
    table = field_map(Scenario)
    _check_field(table["id"], scenario.id, key="id", where=where)
    where["entry"] = entry if entry is not None else f"scenario_{scenario.id}"
    _check_field(table["robot"], scenario.robot, key="robot", where=where)
    _check_tree(scenario.robot, prefix="robot.", where=where)  # the tasks: m, the gains' size
    m = num_outputs(scenario.tasks())
    for f in fields(Scenario):  # the rest, in order
        value = getattr(scenario, f.name)
        if f.name not in ("id", "robot"):
            _check_field(f, value, key=f.name, where=where, m=m)
            if f.is_part and isinstance(value, f.alternatives):
                _check_tree(value, prefix=f"{f.name}.", where=where, m=m)
    _check_simulatable(scenario, where)
    # The checks that relate several fields.
    inertia = scenario.payload.inertia
    if any(2 * moment > sum(inertia) for moment in inertia) or min(inertia) < 0:
        _fail(
            "must be principal moments of inertia: each >= 0 and none larger than the sum of "
            "the other two [kg m²]",
            key="payload.inertia",
            value=inertia,
            where=where,
        )
    scenario.controller.check(
        scenario, lambda message, key, value: _fail(message, key=key, value=value, where=where)
    )
    _check_base_task(scenario, where)
    check_capture(scenario, lambda message, key, value: _fail(message, key=key, value=value,
                                                              where=where))  # fmt: skip
    _check_identification(scenario, where)
    scenario._validated = scenario_to_dict(scenario)  # what passed (a Scenario is mutable)
    return scenario


def is_validated(scenario: Scenario) -> bool:
    """Whether :func:`validate` passed ``scenario`` as it is now: a scenario made by
    ``dataclasses.replace`` is a new one, not validated; one changed in place since is not
    either (its plain data differs from what passed)."""
    data = getattr(scenario, "_validated", None)
    return data is not None and data == scenario_to_dict(scenario)


def validated_data(scenario: Scenario) -> dict:
    """The plain data (``scenario_to_dict``) :func:`validate` passed last, for a caller that
    validated ``scenario`` itself just now (the campaign plan keys each run by it, without a
    second walk); the caller must not change it. ConfigError if it was never validated."""
    data = getattr(scenario, "_validated", None)
    if data is None:
        raise ConfigError(f"scenario {scenario.id} was not validated")
    return data


def _check_identification(scenario: Scenario, where: dict) -> None:
    """``payload.known: identified`` needs an identification window and a law that takes the
    model (``takes_payload_model``); the window ends within the run; the excitation is mapped
    into position tasks only. (Whether it makes every parameter observable needs the model:
    ``simulation.check_scenario``.)"""
    window, known = scenario.identification.window, scenario.payload.known
    if known == IDENTIFIED and window is None:
        _fail("needs identification: !Momentum {start, duration, excitation} (the window whose "
              "estimate becomes the model)", key="payload.known", value=known,
              where=where)  # fmt: skip
    if known == IDENTIFIED and not scenario.controller.takes_payload_model:
        law = type(scenario.controller).__name__
        _fail(f"needs controller !IoDecoupling; !{law} cannot take a new model of the payload",
              key="payload.known", value=known, where=where)  # fmt: skip
    if window is None:
        return
    if window[1] > scenario.duration:
        _fail(f"ends the window at {window[1]:g} s, after the {scenario.duration:g} s run",
              key="identification.duration", value=scenario.identification.duration,
              where=where)  # fmt: skip
    kinds = sorted({task.kind for task in scenario.tasks()} - {"position"})
    if kinds:
        _fail(f"excites position tasks only; this scenario has {', '.join(kinds)} tasks",
              key="identification", value="!Momentum", where=where)  # fmt: skip


def _check_simulatable(scenario: Scenario, where: dict) -> None:
    """What makes a scenario of valid fields one that cannot be simulated in bounded time and
    memory: too many ticks or logged samples (:data:`MAX_TICKS`, :data:`MAX_LOG_SAMPLES`), a
    measurement delay longer than the run, a desired path faster than the control ticks can
    follow (|ω| >= π / period: beyond the Nyquist rate the sampled path aliases, and the
    integrator chases it with ever shorter steps)."""
    duration, controller = scenario.duration, scenario.controller
    ticks = controller.tick_periods()  # the law's own, its period first
    periods = {
        "controller.period": ticks.pop("controller.period"),
        "noise.period": scenario.noise.period,
        "simulator_config.max_step_size": scenario.simulator_config.max_step_size,
        **ticks,
    }
    for key, period in periods.items():
        if duration / period > MAX_TICKS:
            _fail(
                f"gives duration / {key.rsplit('.', 1)[-1]} = {duration / period:.3g} ticks in "
                f"the {duration:g} s run; at most {MAX_TICKS:.0e} (raise it or shorten the run)",
                key=key,
                value=period,
                where=where,
            )
    if duration / scenario.log_period > MAX_LOG_SAMPLES:
        _fail(
            f"gives {duration / scenario.log_period:.3g} logged samples in the {duration:g} s "
            f"run; at most {MAX_LOG_SAMPLES:.0e} (raise it or shorten the run)",
            key="log_period",
            value=scenario.log_period,
            where=where,
        )
    delay = scenario.measurement_delay * controller.period
    if delay > duration:
        _fail(
            f"control periods of {controller.period:g} s are a {delay:g} s delay, longer than "
            f"the {duration:g} s run; at most {math.floor(duration / controller.period)}",
            key="measurement_delay",
            value=scenario.measurement_delay,
            where=where,
        )
    nyquist = math.pi / controller.period
    for i, effector in enumerate(scenario.robot.end_effectors):
        prefix = f"robot.end_effectors[{i}]"
        for key, rate in (
            (f"{prefix}.trajectory.omega", effector.trajectory.omega),
            (f"{prefix}.orientation.rate", effector.orientation.rate),
        ):
            if abs(rate) >= nyquist:
                _fail(
                    f"must be below π / controller.period = {nyquist:.6g} rad/s in size (the "
                    "Nyquist rate of the control ticks: a faster path cannot be followed)",
                    key=key,
                    value=rate,
                    where=where,
                )


def _check_base_task(scenario: Scenario, where: dict) -> None:
    """``base_task`` "pose" needs thrusters; any base task needs a law that takes it (each
    baseline says why it cannot: ``base_task_refusal``). Then the thrusters' own checks."""
    task = scenario.base_task
    if task == "pose" and not scenario.thrusters.positions:
        _fail("needs thrusters (thrusters.positions, directions): holding the base's position "
              "takes a force on it", key="base_task", value=task, where=where)  # fmt: skip
    reason = scenario.controller.base_task_refusal
    if task != "none" and reason:
        law = type(scenario.controller).__name__
        _fail(f"needs controller !IoDecoupling; !{law} cannot take it ({reason})",
              key="base_task", value=task, where=where)  # fmt: skip
    _check_thrusters(scenario, where)


#: The farthest a thruster may sit from the base's origin, per coordinate [m]: far beyond any
#: spacecraft's body (and its booms), short of overflowing the wrench's lever arms.
MAX_THRUSTER_REACH = 1e3


def _check_thrusters(scenario: Scenario, where: dict) -> None:
    """A thruster set is one position per direction; it has something to do (a base task or
    the wheels' unloading); it makes, with forces >= 0, every base wrench it is asked for (the
    law's rows, ``thrust_rows``, and the unloading's torque: ``actuators.wrench_deficiency``);
    the unloading needs wheels; the compensation and the law's null space take thrusters."""
    thrusters, wheels = scenario.thrusters, scenario.reaction_wheels
    if not (thrusters.positions or thrusters.directions):
        if thrusters.unload_above > 0:
            _fail("needs thrusters (thrusters.positions, directions) to unload the wheels",
                  key="thrusters.unload_above", value=thrusters.unload_above,
                  where=where)  # fmt: skip
        return
    if len(thrusters.positions) != len(thrusters.directions):
        _fail(f"must have one position per direction ({len(thrusters.directions)})",
              key="thrusters.positions", value=thrusters.positions, where=where)  # fmt: skip
    reach = max((abs(x) for p in thrusters.positions for x in p), default=0.0)
    if reach > MAX_THRUSTER_REACH:
        _fail(f"must lie within {MAX_THRUSTER_REACH:g} m of the base's origin (each coordinate)",
              key="thrusters.positions", value=thrusters.positions, where=where)  # fmt: skip
    if thrusters.unload_above > 0:
        why = (
            "needs reaction wheels to unload (reaction_wheels.axes)" if not wheels.axes
            else "needs the wheels to hold the attitude (base_task 'attitude' or 'pose')"
            if scenario.base_task == "none"
            else "needs a sampled law (its switch reads the wheels at the ticks)"
            if getattr(scenario.controller, "mode", "sampled") == "continuous"
            else ""
        )  # fmt: skip
        if why:
            _fail(why, key="thrusters.unload_above", value=thrusters.unload_above, where=where)
    rows = thrust_rows(scenario)
    needed = sorted(set(rows) | ({0, 1, 2} if thrusters.unload_above > 0 else set()))
    if not needed:
        _fail("leaves the thrusters nothing to do: use 'attitude' or 'pose', or "
              "thrusters.unload_above > 0", key="base_task", value=scenario.base_task,
              where=where)  # fmt: skip
    from ffsat_drake.actuators import thrust_matrix, wrench_deficiency  # scipy: only here

    A = thrust_matrix(positions=thrusters.positions, directions=thrusters.directions)
    missing = wrench_deficiency(A, rows=needed)
    if missing:
        _fail(f"cannot make the base wrench asked of them: {missing}", key="thrusters.directions",
              value=thrusters.directions, where=where)  # fmt: skip
    reason = scenario.compensation.thrust_refusal
    if reason:
        _fail(f"cannot run with thrusters ({reason})", key="compensation",
              value=f"!{type(scenario.compensation).__name__}", where=where)  # fmt: skip
    if rows and getattr(scenario.controller, "null_space", None) == "base_rate":
        _fail("assumes a zero momentum, which the thrusters change; use 'damp_joints'",
              key="controller.null_space", value="base_rate", where=where)  # fmt: skip
