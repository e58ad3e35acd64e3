"""Hostile input (issue 27): whatever a user feeds ``python -m ffsat_drake.run`` and ``.sweep``,
the command either gets to the simulation with scenarios that can be simulated, or refuses with
exit code 2 and one line on stderr, before anything is simulated — never a traceback, a hang or
an unbounded read.

The property tests mutate valid scenario and campaign files (values, tags, structure, the text
itself) and call the commands' ``main()`` in this process with the simulation replaced by a stub
(:class:`Reached`), so nothing runs. The regression tests below them are the audit's cases.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import subprocess
import sys
import time
import tracemalloc
import typing
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from pydrake.systems.sensors import RotaryEncoders

from ffsat_drake import run, sweep
from ffsat_drake.campaigns.plan import Campaign, load_campaign, plan
from ffsat_drake.config import (
    CircleTrajectory,
    ConfigError,
    Encoder,
    IoDecoupling,
    Scenario,
    load_scenarios,
    read_yaml,
    scenario_to_dict,
    validate,
    with_trajectory,
)
from ffsat_drake.util import brief

ROOT = Path(__file__).resolve().parents[1]


class Reached(Exception):
    """Raised by the stub that stands in for the simulation: the command got that far."""

    def __init__(self, scenarios):
        super().__init__("reached the simulation")
        self.scenarios = scenarios


def _stub_run(*, scenarios, **_):
    raise Reached(list(scenarios))


def _stub_campaign(*, runs, **_):
    raise Reached([r.scenario for r in runs])


def call(main, argv: list[str]):
    """(exit code or None if the simulation was reached, stdout, stderr, scenarios reached)."""
    out, err = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(run, "run", _stub_run)
        patch.setattr(sweep, "run_campaign", _stub_campaign)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except Reached as reached:
                return None, out.getvalue(), err.getvalue(), reached.scenarios
    return code, out.getvalue(), err.getvalue(), None


def _numbers(data):
    """Every number in plain data."""
    if isinstance(data, dict):
        for value in data.values():
            yield from _numbers(value)
    elif isinstance(data, list):
        for value in data:
            yield from _numbers(value)
    elif isinstance(data, int | float) and not isinstance(data, bool):
        yield data


def assert_simulatable(s: Scenario) -> None:
    """The issue's bounds, restated from the issue (not from config.checks): finite numbers,
    at most 1e7 ticks of any sampled part and 1e6 logged samples in the run, a measurement
    delay within the run, paths below the control ticks' Nyquist rate, encoder ticks Drake
    takes (checked by building the encoder block)."""
    assert all(math.isfinite(x) for x in _numbers(scenario_to_dict(s)))
    period = s.controller.period
    for tick in (period, s.noise.period, s.simulator_config.max_step_size):
        assert s.duration / tick <= 1e7
    assert s.duration / s.log_period <= 1e6
    assert s.measurement_delay * period <= s.duration
    for e in s.robot.end_effectors:
        assert abs(e.trajectory.omega) * period < math.pi
        assert abs(e.orientation.rate) * period < math.pi
    if isinstance(s.joint_sensor, Encoder):
        RotaryEncoders(3, [0, 1, 2], [s.joint_sensor.ticks_per_revolution] * 3)


def assert_one_line_refusal(code, out: str, err: str, prog: str) -> None:
    assert code == 2, (code, out, err)
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith(f"{prog}: error: "), err
    assert len(err) < 1500, err  # values are quoted in short (util.brief)


# ---------------------------------------------------------------------------------------------
# Writing mutated documents as YAML text (flow style, tags, repeated keys, raw scalars).


@dataclasses.dataclass(frozen=True)
class Raw:
    """A scalar written as it is (e.g. a 5000-digit integer, which Python cannot print)."""

    text: str


@dataclasses.dataclass(frozen=True)
class Repeated:
    """A mapping whose key ``key`` is written twice."""

    mapping: dict
    key: object


def emit(value) -> str:
    if isinstance(value, Raw):
        return value.text
    if isinstance(value, Repeated):
        body = emit(value.mapping)
        extra = f"{emit(value.key)}: {emit(value.mapping[value.key])}"
        return body[:-1] + (", " if len(body) > 2 else "") + extra + "}"
    if isinstance(value, dict):
        tag = value.get("_tag")
        items = ", ".join(f"{emit(k)}: {emit(v)}" for k, v in value.items() if k != "_tag")
        return (f"{tag} " if isinstance(tag, str) else "") + "{" + items + "}"
    if isinstance(value, list):
        return "[" + ", ".join(emit(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    return json.dumps(str(value))  # JSON's double-quoted strings are YAML's


def emit_document(document: dict) -> str:
    return "".join(f"{emit(k)}: {emit(v)}\n" for k, v in document.items())


TAGS = ["!IoDecoupling", "!GjmRmrc", "!GjmTranspose", "!JointPd", "!LowPass", "!Kalman",
        "!NoCompensation", "!Encoder", "!GaussianNoise", "!AdditiveNoise", "!BaseNoise",
        "!TrueBaseState", "!Nope"]  # fmt: skip

HOSTILE_NUMBERS = [10**400, -(10**400), 2**31 - 1, 2**31, 2**32, 2**63, -1, 0, 1, 10**8,
                   1e-300, 1e300, -0.0, 1e6, 1e-12, 1e-6, 3141.6, math.nan, math.inf,
                   -math.inf, Raw("9" * 5000)]  # fmt: skip

leaf = st.one_of(
    st.sampled_from(HOSTILE_NUMBERS),
    st.integers(min_value=-(10**12), max_value=10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.just("x" * 5000),
    st.booleans(),
    st.none(),
)
hostile = st.recursive(
    leaf,
    lambda children: st.one_of(
        st.lists(children, max_size=4),
        st.dictionaries(st.text(max_size=6), children, max_size=3),
        st.tuples(
            st.sampled_from(TAGS), st.dictionaries(st.text(max_size=6), children, max_size=2)
        ).map(lambda t: {"_tag": t[0], **t[1]}),
    ),
    max_leaves=6,
)


def _paths(node, prefix=()):
    """Every (path, value) below ``node``: mapping keys and list indices."""
    items = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else ()
    )
    for key, value in items:
        if key == "_tag":
            continue
        yield prefix + (key,), value
        yield from _paths(value, prefix + (key,))


def _replace(node, path, make):
    """A copy of ``node`` with the value at ``path`` replaced by ``make(old)`` (a value, or
    _DELETE to remove it)."""
    if not path:
        return make(node)
    head, rest = path[0], path[1:]
    copy = dict(node) if isinstance(node, dict) else list(node)
    new = _replace(node[head], rest, make)
    if new is _DELETE:
        del copy[head]
    else:
        copy[head] = new
    return copy


_DELETE = object()


@st.composite
def mutated(draw, base: dict):
    """``base`` with 1-3 mutations: a value replaced by a hostile one, a key deleted or written
    twice, an unknown key added, a tag swapped or dropped, a value wrapped in a list; then, at
    times, a slice of its text replaced by YAML punctuation."""
    document = base
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(document))
        path, value = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["replace", "replace", "delete", "repeat", "unknown", "tag",
                                   "wrap"]))  # fmt: skip
        if op == "replace":
            new = draw(hostile)
            document = _replace(document, path, lambda old, new=new: new)
        elif op == "delete":
            document = _replace(document, path, lambda old: _DELETE)
        elif op == "repeat" and isinstance(value, dict) and value:
            key = draw(st.sampled_from([k for k in value if k != "_tag"] or ["_tag"]))
            document = _replace(document, path, lambda old, key=key: Repeated(old, key))
        elif op == "unknown" and isinstance(value, dict):
            name, new = draw(st.text(min_size=1, max_size=8)), draw(hostile)
            document = _replace(document, path, lambda old, n=name, v=new: {**old, n: v})
        elif op == "tag" and isinstance(value, dict):
            tag = draw(st.sampled_from([*TAGS, None]))
            document = _replace(
                document, path, lambda old, tag=tag: {**old, "_tag": tag} if tag else
                {k: v for k, v in old.items() if k != "_tag"}
            )  # fmt: skip
        elif op == "wrap":
            document = _replace(document, path, lambda old: [old])
        if isinstance(document, Repeated):
            break
    text = emit_document(document) if isinstance(document, dict) else emit(document)
    if draw(st.integers(0, 4)) == 0:
        start = draw(st.integers(0, len(text)))
        end = draw(st.integers(start, min(len(text), start + 20)))
        junk = draw(st.text(alphabet="{}[]:,!&*-'\" \n\t#|>%@`ab09.eE", max_size=8))
        text = text[:start] + junk + text[end:]
    return text


SCENARIOS = {
    "defaults": {"duration": 5.0},
    "scenario_0": {
        "noise": {"delta_q": 1e-3, "delta_v": 1e-3, "period": 1e-3},
        "controller": {
            "_tag": "!IoDecoupling",
            "kp": 10.0,
            "kd": [50.0, 50.0, 50.0],
            "period": 1e-3,
        },  # fmt: skip
        "measurement_delay": 2,
        "log_period": 0.01,
        "simulator_config": {"max_step_size": 2e-3},
    },
    "scenario_9": {
        "description": "mine",
        "seed": 7,
        "joint_sensor": {"_tag": "!Encoder", "ticks_per_revolution": 4096},
        "compensation": {"_tag": "!LowPass", "cutoff": 300.0},
        "robot": {
            "initial_joint_positions": {"joint1": 0.6, "joint2": -1.0, "joint3": -0.3},
            "end_effectors": [
                {
                    "frame": "end_effector",
                    "trajectory": {"radius": 0.5, "omega": 0.1, "center": [2.3, 0.1, 0.0]},
                }
            ],
        },  # fmt: skip
        "torque_limit": 5.0,
    },
}

CAMPAIGN = {
    "scenarios": [0, 4],
    "seeds": 2,
    "duration": 2.0,
    "scale_noise": [1.0],
    "kp": [10.0],
    "laws": ["io_decoupling"],
    "vary": {"measurement_delay": [0, 1], "noise.delta_v": ["1e-3"]},
}

HYPOTHESIS = settings(
    max_examples=40,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def run_argv(config: Path, out: Path) -> list[str]:
    return ["--config", str(config), "--scenarios", "0", "9", "--jobs", "1", "--out", str(out)]


def test_the_unmutated_files_reach_the_simulation(tmp_path):
    # The properties below could pass by refusing everything: these two must get through.
    config = tmp_path / "s.yaml"
    config.write_text(emit_document(SCENARIOS))
    code, _, err, scenarios = call(run.main, run_argv(config, tmp_path / "out"))
    assert code is None and err == "" and [s.id for s in scenarios] == [0, 9]
    campaign = tmp_path / "c.yaml"
    campaign.write_text(emit_document(CAMPAIGN))
    code, _, err, scenarios = call(sweep.main, ["--campaign", str(campaign), "--jobs", "1",
                                                "--out", str(tmp_path / "c")])  # fmt: skip
    assert code is None and err == "" and len(scenarios) == 2 * 2 * 2  # seeds, ids, delays


@HYPOTHESIS
@given(text=mutated(SCENARIOS))
def test_a_mutated_scenario_file_is_simulatable_or_refused_in_one_line(tmp_path, text):
    config = tmp_path / "s.yaml"
    config.write_text(text, encoding="utf-8")
    code, out, err, scenarios = call(run.main, run_argv(config, tmp_path / "out"))
    event("refused" if scenarios is None else "reached")
    if scenarios is None:
        assert_one_line_refusal(code, out, err, run.PROG)
    else:
        for scenario in scenarios:
            assert_simulatable(scenario)


@settings(HYPOTHESIS, max_examples=25)  # a plan costs more than a scenario file
@given(text=mutated(CAMPAIGN))
def test_a_mutated_campaign_file_is_simulatable_or_refused_in_one_line(tmp_path, text):
    campaign = tmp_path / "c.yaml"
    campaign.write_text(text, encoding="utf-8")
    argv = ["--campaign", str(campaign), "--jobs", "1", "--out", str(tmp_path / "c")]
    code, out, err, scenarios = call(sweep.main, argv)
    event("refused" if scenarios is None else "reached")
    if scenarios is None:
        assert_one_line_refusal(code, out, err, sweep.PROG)
    else:
        assert len(scenarios) <= 100_000
        for scenario in {id(s): s for s in scenarios}.values():
            assert_simulatable(scenario)


# ---------------------------------------------------------------------------------------------
# Regressions: the audit's cases, one by one.

BOMB_ANCHORS = "\n".join(
    ['_a0: &a0 ["lol"]']
    + [f"_a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 10)]
)  # 9**9 ~ 3.9e8 nodes once expanded, in 300 bytes

BOMBS = {
    "description": "scenario_0:\n  description: *a9\n",
    "kp": "scenario_0:\n  controller: !IoDecoupling {kp: *a9}\n",
    "unknown key": "scenario_0:\n  whatever: *a9\n",
    "initial_joint_positions": "scenario_0:\n  robot: {initial_joint_positions: *a9}\n",
}


def _measured(function):
    """(result, seconds, peak MB of Python allocations) of ``function()``."""
    tracemalloc.start()
    start = time.perf_counter()
    try:
        result = function()
    finally:
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
    return result, seconds, peak


@pytest.mark.parametrize("where", list(BOMBS))
def test_an_alias_bomb_in_a_scenario_file_is_refused_at_once(tmp_path, where):
    config = tmp_path / "bomb.yaml"
    config.write_text(BOMB_ANCHORS + "\n" + BOMBS[where])
    (code, out, err, _), seconds, peak = _measured(
        lambda: call(run.main, run_argv(config, tmp_path / "out"))
    )
    assert_one_line_refusal(code, out, err, run.PROG)
    assert "expands to more than 100000 nodes" in err
    assert seconds < 10 and peak < 200, (seconds, peak)  # a generous bound: the point is a hang


def test_an_alias_bomb_in_a_campaign_vary_is_refused_at_once(tmp_path):
    campaign = tmp_path / "bomb.yaml"
    campaign.write_text(BOMB_ANCHORS + "\nseeds: 1\nvary: {noise.delta_q: *a9}\n")
    argv = ["--campaign", str(campaign), "--out", str(tmp_path / "c")]
    (code, out, err, _), seconds, peak = _measured(lambda: call(sweep.main, argv))
    assert_one_line_refusal(code, out, err, sweep.PROG)
    assert "expands to more than 100000 nodes" in err
    assert seconds < 10 and peak < 200, (seconds, peak)


def test_the_node_budget_counts_every_node_and_every_use_of_an_alias(tmp_path, monkeypatch):
    from ffsat_drake.config import reading

    assert reading.MAX_NODES == 100_000
    monkeypatch.setattr(reading, "MAX_NODES", 1000)  # the same count, on smaller files
    path = tmp_path / "f.yaml"
    # A mapping, its key, a sequence and its n items: 3 + n nodes.
    # Root, 2 keys, &a's sequence of 9 items (10 nodes), _b's sequence of u aliases of it:
    # 1 + 2 + 10 + 1 + 10 u nodes (an alias counts all it expands to, every time).
    cases = [
        ("_x: [" + ", ".join(["0"] * 997) + "]\n", True),
        ("_x: [" + ", ".join(["0"] * 998) + "]\n", False),
        ("_a: &a [" + ", ".join(["0"] * 9) + "]\n_b: [" + ", ".join(["*a"] * 98) + "]\n", True),
        ("_a: &a [" + ", ".join(["0"] * 9) + "]\n_b: [" + ", ".join(["*a"] * 99) + "]\n", False),
        ("_a: &a {k: [1, 2]}\n_b: {<<: *a, j: 3}\n", True),  # a merge key is an alias too
    ]
    for text, fits in cases:
        path.write_text(text)
        if fits:
            assert read_yaml(path) == {}
        else:
            with pytest.raises(ConfigError, match="more than 1000 nodes"):
                read_yaml(path)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("_a: &a [*a]\n", "an alias inside the node it refers to"),
        ("[" * 50_000 + "]" * 50_000, "nested too deeply"),
        ("scenario_0: {description: " + "9" * 5000 + "}\n", "an integer of 5000 digits"),
    ],
    ids=["alias loop", "deep nesting", "5000-digit integer"],
)
def test_unreadable_documents_are_one_line_errors(tmp_path, text, expected):
    path = tmp_path / "f.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=expected) as info:
        read_yaml(path)
    assert "\n" not in str(info.value) and len(str(info.value)) < 300


def test_files_over_1_mib_are_refused_unread(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("_x: " + "a" * (1024 * 1024) + "\n")
    for load in (read_yaml, load_scenarios, load_campaign):
        with pytest.raises(ConfigError, match=r"larger than 1048576 bytes \(1 MiB\)"):
            load(path)
    path.write_text("_x: " + "a" * (1024 * 1024 - 5) + "\n")  # exactly 1 MiB: read
    assert path.stat().st_size == 1024 * 1024 and read_yaml(path) == {}


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_dev_zero_is_refused_not_read_forever():
    for load in (read_yaml, load_scenarios, load_campaign):
        with pytest.raises(ConfigError, match="larger than 1048576 bytes"):
            load(Path("/dev/zero"))


def test_brief_quotes_a_short_prefix():
    assert brief("abc") == "'abc'" and brief([1.5, "x", {"a": None}]) == "[1.5, 'x', {'a': None}]"
    assert brief((1,)) == "(1,)" and brief({}) == "{}"
    for value in ("x" * 5000, list(range(10**6)), {"k" * 200: 1}, 10**400, [["y" * 100] * 100]):
        text = brief(value)
        assert len(text) == 81 and text.endswith("…")
        try:
            full = repr(value)
        except ValueError:  # Python will not print an int of more than 4300 digits
            continue
        assert text[:80] == full[:80]
    assert brief(10**5000).startswith("<an integer of ")


def test_messages_quote_long_values_in_short(tmp_path):
    long = "x" * 5000
    cases = [  # checks._fail, files.py (unknown key, wrong type), plan.load_campaign
        lambda: validate(dataclasses.replace(Scenario(), description=[long])),
        lambda: load_scenarios(_write(tmp_path, f"scenario_0: {{whatever: {long}}}\n")),
        lambda: load_scenarios(_write(tmp_path, f"scenario_0: {{noise: {{delta_q: {long}}}}}\n")),
        lambda: load_campaign(_write(tmp_path, f"whatever: {long}\n")),
        lambda: load_campaign(_write(tmp_path, f"laws: {long}\n")),
        lambda: load_scenarios(_write(tmp_path, f"scenario_0: {{controller: {long}}}\n")),
        lambda: load_scenarios(_write(tmp_path, f"scenario_0: {{controller: !{long} {{}}}}\n")),
    ]
    for case in cases:
        with pytest.raises(ConfigError) as info:
            case()
        message = str(info.value)
        assert "x" * 70 in message and "x" * 81 not in message, message[:300]
        assert "…" in message and len(message) < 800


def _write(tmp_path: Path, text: str, name: str = "f.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, key",
    [
        ("scenario_0: {controller: !IoDecoupling {kp: %s}}", "controller.kp"),
        ("scenario_0: {duration: %s}", "duration"),
        ("scenario_0: {noise: {delta_u: %s}}", "noise.delta_u"),
        ("scenario_0: {robot: {initial_joint_positions: {joint1: %s}}}",
         "robot.initial_joint_positions"),
        ("scenario_0: {payload: {offset: [0, 0, %s]}}", "payload.offset"),
    ],
)  # fmt: skip
def test_a_400_digit_number_is_refused_naming_its_key(tmp_path, text, key):
    with pytest.raises(ConfigError) as info:
        load_scenarios(_write(tmp_path, text % ("9" * 400) + "\n"))
    assert info.value.key == key and str(info.value).count("9") <= 80 + 2


@pytest.mark.parametrize("key", ["duration", "kp", "scale_noise"])
def test_a_400_digit_number_in_a_campaign_is_refused(tmp_path, key):
    with pytest.raises(ConfigError, match=f"{key} = 9{{80}}…: must be"):
        load_campaign(_write(tmp_path, f"{key}: {'9' * 400}\n"))


def _bounded_numbers():
    """(dotted key, dataclass, field) of every numeric field with a declared min or max."""
    from ffsat_drake.config import controllers, types

    kinds = [k for m in (types, controllers) for k in vars(m).values()
             if dataclasses.is_dataclass(k) and isinstance(k, type)]  # fmt: skip
    return [
        pytest.param(kind, f, id=f"{kind.__name__}.{f.name}")
        for kind in kinds
        for f in dataclasses.fields(kind)
        if f.type in (int, float) and ("max" in f.metadata or "min" in f.metadata)
    ]


def test_the_declared_ranges_are_the_physical_ones():
    # The issue's bounds, from outside the code: angles' errors at most half a turn, a C++ int
    # of encoder ticks, no period below a microsecond.
    declared = {p.id: (p.values[1].metadata.get("min"), p.values[1].metadata.get("max"))
                for p in _bounded_numbers()}  # fmt: skip
    assert declared["UniformNoise.delta_q"] == (None, math.pi)
    assert declared["GaussianNoise.sigma_q"] == (None, math.pi)
    assert declared["BaseNoise.attitude"] == (None, math.pi)
    assert declared["Encoder.ticks_per_revolution"] == (None, 2**31 - 1)
    assert declared["Scenario.id"] == (None, 2**32 - 1 - 1000)
    for law in ("IoDecoupling", "GjmRmrc", "GjmTranspose", "JointPd"):
        assert declared[f"{law}.period"] == (1e-6, None)
    assert declared["UniformNoise.period"] == (1e-6, None)


@pytest.mark.parametrize("kind, f", _bounded_numbers())
def test_each_declared_range_is_checked(kind, f):
    """Just beyond ``min``/``max`` is refused with the key and the bound; the bound itself is
    allowed by the field check (the run may still be refused by a check across fields)."""
    for name, beyond in (
        ("min", lambda x: x / 2),
        ("max", lambda x: x + 1 if f.type is int else x * 1.5),
    ):
        if name not in f.metadata:
            continue
        bound = f.metadata[name]
        scenario = _with_field(kind, f.name, beyond(bound))
        with pytest.raises(ConfigError) as info:
            validate(scenario)
        assert info.value.key.endswith(f.name), str(info.value)
        shown = f"{bound:g}" if f.type is float else str(bound)
        assert f"{'>=' if name == 'min' else '<='} {shown}" in str(info.value)


def _with_field(kind, name: str, value) -> Scenario:
    """A Scenario whose part of type ``kind`` has ``name`` = ``value`` (the part put in place)."""
    from ffsat_drake.config import BaseNoise, GaussianNoise, GjmRmrc, GjmTranspose, JointPd

    part = dataclasses.replace(kind(), **{name: value})
    s = Scenario()
    if kind is Scenario:
        return dataclasses.replace(s, **{name: value})
    if kind in (IoDecoupling, GjmRmrc, GjmTranspose, JointPd):
        return dataclasses.replace(s, controller=part)
    if kind in (Encoder, GaussianNoise):
        return dataclasses.replace(s, joint_sensor=part)
    if kind is BaseNoise:
        return dataclasses.replace(s, base_sensor=part)
    field = next(
        f.name
        for f in dataclasses.fields(Scenario)
        if f.type is kind or kind in typing.get_args(f.type)  # a part, or an alternative of one
    )
    return dataclasses.replace(s, **{field: part})


def test_encoder_ticks_stop_at_what_drakes_encoders_take():
    # RotaryEncoders takes a C++ int: 2**31 - 1 builds, 2**31 does not.
    RotaryEncoders(3, [0, 1, 2], [2**31 - 1] * 3)
    with pytest.raises(TypeError):
        RotaryEncoders(3, [0, 1, 2], [2**31] * 3)
    largest = dataclasses.replace(Scenario(), joint_sensor=Encoder(ticks_per_revolution=2**31 - 1))
    assert validate(largest) is largest
    with pytest.raises(ConfigError, match=r"ticks_per_revolution = 2147483648: .* <= 2147483647"):
        validate(dataclasses.replace(Scenario(), joint_sensor=Encoder(ticks_per_revolution=2**31)))


def _scenario(duration=5.0, **changes) -> Scenario:
    return dataclasses.replace(Scenario(), duration=duration, **changes)


def test_a_measurement_delay_longer_than_the_run_is_refused():
    # 5 s at the 1 ms control period: 5000 periods fit, 5001 do not.
    assert validate(_scenario(measurement_delay=5000)).measurement_delay == 5000
    with pytest.raises(ConfigError, match=r"measurement_delay = 5001: .* longer than the 5 s run"):
        validate(_scenario(measurement_delay=5001))
    with pytest.raises(ConfigError, match=r"measurement_delay = 100000000: .*<= 1000000"):
        validate(_scenario(measurement_delay=100_000_000))


def test_too_many_ticks_or_samples_are_refused():
    from ffsat_drake.config import JointPd, UniformNoise, default_simulator_config

    with pytest.raises(ConfigError, match=r"noise.period = 1e-300: .*>= 1e-06"):
        validate(_scenario(noise=UniformNoise(period=1e-300)))
    # 100 s of noise draws every 1e-5 s: 1e7 ticks fit, 1.25e7 do not.
    assert validate(_scenario(100.0, noise=UniformNoise(period=1e-5)))
    with pytest.raises(ConfigError, match=r"noise.period = 8e-06: .*1.25e\+07 ticks"):
        validate(_scenario(100.0, noise=UniformNoise(period=8e-6)))
    with pytest.raises(ConfigError, match=r"log_period = 1e-12: .*5e\+12 logged samples"):
        validate(_scenario(log_period=1e-12))
    assert validate(_scenario(log_period=5e-6))  # 1e6 samples
    with pytest.raises(ConfigError, match=r"log_period = 4e-06: gives 1.25e\+06 logged samples"):
        validate(_scenario(log_period=4e-6))
    config = default_simulator_config()
    config.max_step_size = 1e-9
    with pytest.raises(ConfigError, match=r"simulator_config.max_step_size = 1e-09: .*5e\+09"):
        validate(_scenario(simulator_config=config))
    with pytest.raises(ConfigError, match=r"controller.path_step = 1e-09: "):
        validate(_scenario(controller=JointPd(path_step=1e-9)))


@pytest.mark.parametrize("where", ["trajectory", "orientation"])
def test_a_path_beyond_the_control_rates_nyquist_rate_is_refused(where):
    from ffsat_drake.config import EndEffector, OrientationTrajectory

    def with_rate(rate, period=1e-3):
        part = (CircleTrajectory(omega=rate) if where == "trajectory"
                else OrientationTrajectory(rate=rate))  # fmt: skip
        effector = dataclasses.replace(EndEffector(), **{where: part})
        robot = dataclasses.replace(Scenario().robot, end_effectors=[effector])
        return _scenario(robot=robot, controller=IoDecoupling(period=period))

    key = "omega" if where == "trajectory" else "rate"
    nyquist = math.pi / 1e-3  # rad/s
    assert validate(with_rate(-0.999 * nyquist))
    for rate in (nyquist, -1e6, 1e6):
        with pytest.raises(ConfigError, match=rf"{where}\.{key} = .*: must be below π / "):
            validate(with_rate(rate))
    assert validate(with_rate(1e6, period=1e-6 * 3))  # a faster controller follows it


def test_with_trajectory_keeps_the_nyquist_check():
    fast = with_trajectory(_scenario(), CircleTrajectory(omega=1e6))
    with pytest.raises(ConfigError, match="Nyquist"):
        validate(fast)


def test_a_campaign_of_too_many_runs_is_refused_before_planning():
    start = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        plan(Campaign(seeds=100_000_000))
    assert time.perf_counter() - start < 60  # does not hang planning 9e8 runs
    assert "100000000 seed(s) × 9 grid point(s) = 900000000 runs; at most 100000" in str(info.value)
    # Each of 2 scenarios: with joint_pd 3 noise scales × 2 values of a field, with
    # io_decoupling the same times its 2-value Kp grid (the paper law's only): 36 points.
    campaign = Campaign(seeds=3000, scenarios=[0, 1], laws=["io_decoupling", "joint_pd"],
                        scale_noise=[0.0, 1.0, 2.0], kp=[5.0, 10.0],
                        vary={"measurement_delay": [0, 1]})  # fmt: skip
    points = 2 * (3 * 2 * 2) + 2 * (3 * 2)
    with pytest.raises(ConfigError, match=rf"3000 seed\(s\) × {points} grid point\(s\)"):
        plan(campaign)


@pytest.mark.parametrize("path, expected", [("seed", "--seeds N"), ("id", "id is not variable")])
def test_seed_and_id_cannot_be_varied(tmp_path, path, expected):
    argv = ["--seeds", "2", "--vary", f"{path}=1,2", "--out", str(tmp_path / "c")]
    code, out, err, _ = call(sweep.main, argv)
    assert_one_line_refusal(code, out, err, sweep.PROG)
    assert f"vary {path}: " in err and expected in err
    with pytest.raises(ConfigError, match=expected):  # a campaign file's vary likewise
        load_and_plan = load_campaign(_write(tmp_path, f"seeds: 1\nvary: {{{path}: [1, 2]}}\n"))
        plan(load_and_plan)


@pytest.mark.parametrize("main, prog", [(run.main, run.PROG), (sweep.main, sweep.PROG)])
def test_an_empty_out_is_refused(tmp_path, monkeypatch, main, prog):
    monkeypatch.chdir(tmp_path)
    code, out, err, _ = call(main, ["--out", "", "--scenarios", "0"])
    assert_one_line_refusal(code, out, err, prog)
    assert "argument --out: '' names no folder" in err and list(tmp_path.iterdir()) == []


def test_an_empty_out_is_refused_by_workspace(tmp_path, monkeypatch):
    from ffsat_drake import workspace

    monkeypatch.chdir(tmp_path)
    code, out, err, _ = call(workspace.main, ["--out", " "])
    assert_one_line_refusal(code, out, err, workspace.PROG)
    assert list(tmp_path.iterdir()) == []


def test_a_campaign_value_of_the_wrong_kind_is_one_line(tmp_path):
    for text in ("laws: [{a: 1}]\n", "compensation: [lowpass]\n", "robot: {a: 1}\n"):
        with pytest.raises(ConfigError, match="must be"):
            load_campaign(_write(tmp_path, text))


#: Runs ``python -m MODULE ARGS`` and writes the process's peak RSS (VmHWM, KiB) and whether
#: the simulation's modules were loaded.
_WRAPPER = """
import re, runpy, sys
sys.argv = [{module!r}, *{args!r}]
try:
    runpy.run_module({module!r}, run_name="__main__", alter_sys=True)
finally:
    status = open("/proc/self/status").read()
    with open({report!r}, "w") as f:
        hwm = re.search(r"VmHWM:\\s+(\\d+)", status)[1]
        f.write(f"{{hwm}} {{'ffsat_drake.simulation' in sys.modules}}")
"""


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["-m", "ffsat_drake.run", "--config", "/dev/zero"], "larger than 1048576 bytes"),
        (["-m", "ffsat_drake.sweep", "--campaign", "BOMB"], "expands to more than 100000 nodes"),
    ],
    ids=["run /dev/zero", "sweep alias bomb"],
)
def test_the_commands_refuse_in_one_line(tmp_path, argv, expected):
    """As a user runs them, in a process of their own: one line, exit 2, nothing written, and
    under the issue's 200 MB peak (the process's own high-water mark, VmHWM: ``ru_maxrss`` would
    carry over the forking parent's, a test worker's); the simulation's modules are never
    loaded. A wrapper runs the command as ``python -m`` does and reports both."""
    bomb = _write(tmp_path, BOMB_ANCHORS + "\nseeds: 1\nvary: {noise.delta_q: *a9}\n")
    argv = [str(bomb) if a == "BOMB" else a for a in argv] + ["--out", str(tmp_path / "out")]
    report = tmp_path / "report.txt"
    wrapper = _WRAPPER.format(module=argv[1], args=argv[2:], report=str(report))
    done = subprocess.run([sys.executable, "-c", wrapper], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)  # fmt: skip
    assert done.returncode == 2 and done.stdout == "", done.stderr
    assert done.stderr.count("\n") == 1 and expected in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()
    peak_kib, simulation_loaded = report.read_text().split()
    assert int(peak_kib) < 200 * 1024 and simulation_loaded == "False"


def test_a_400_digit_number_set_in_python_is_refused_naming_its_key():
    for key, scenario in (
        ("controller.kp", dataclasses.replace(Scenario(), controller=IoDecoupling(kp=10**400))),
        ("duration", dataclasses.replace(Scenario(), duration=10**400)),
    ):
        with pytest.raises(ConfigError) as info:
            validate(scenario)
        assert info.value.key == key and "…" in str(info.value)


def test_a_long_field_path_is_refused_in_short(tmp_path):
    long = "noise." + "x" * 5000
    code, out, err, _ = call(sweep.main, ["--seeds", "1", "--vary", f"{long}=1", "--out",
                                          str(tmp_path / "c")])  # fmt: skip
    assert_one_line_refusal(code, out, err, sweep.PROG)
    assert "a field path has at most 200 characters" in err and "x" * 81 not in err
