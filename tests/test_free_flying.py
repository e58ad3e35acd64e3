"""The free-flying base in scenarios: reaction wheels as a scenario part (``reaction_wheels``,
``parts.add_wheel_limits``) and the base's attitude as a task (``base_task: attitude``).

The physics checks are against things the code under test does not compute: the conservation
of the system's angular momentum (the wheels are internal), the closed-form solution of
ë + K_d ė + K_p e = 0 from the initial error and rate, and the limits as configured."""

import dataclasses

import numpy as np
import pytest
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import DiagramBuilder

from ffsat_drake.config import (
    ConfigError,
    Encoder,
    IoDecoupling,
    JointPd,
    Kalman,
    LowPass,
    ReactionWheels,
    Scenario,
    neutral_fields,
    scenario_to_dict,
    validate,
    without_neutral,
)
from ffsat_drake.parts import PARTS, ScenarioDiagram, add_robot
from ffsat_drake.plant import base_body_of
from ffsat_drake.simulation import build_diagram, check_scenario, make_simulator, simulate

KP, KD = 10.0, 50.0  # the paper's gains (IoDecoupling's defaults)
AXES = np.eye(3).tolist()
STRONG = ReactionWheels(axes=AXES, max_torque=1e3, max_speed=1e4)  # never reached here


def _wheeled(*, wheels=STRONG, duration=1.0, accuracy=1e-6) -> Scenario:
    """The paper's scenario, noiseless, with ``wheels`` and base_task attitude, the law in its
    continuous mode (the exact closed loop), RK3 at ``accuracy`` (1e-6, as the paper's own
    closed-form test in test_io_decoupling; the default 1e-8 costs 4x the steps here)."""
    scenario = Scenario(
        duration=duration,
        reaction_wheels=wheels,
        base_task="attitude",
        controller=IoDecoupling(mode="continuous"),
    )
    scenario.simulator_config.accuracy = accuracy
    return validate(scenario)


# --- configuration -------------------------------------------------------------------------


def test_no_wheels_and_no_base_task_are_neutral():
    """The defaults leave a run's key as it was: both fields drop out of the hashed data."""
    neutral = neutral_fields()
    assert neutral["base_task"] == "none"
    assert neutral["reaction_wheels"]["axes"] == []
    assert "reaction_wheels" not in without_neutral(scenario_to_dict(Scenario()))
    assert "base_task" not in without_neutral(scenario_to_dict(Scenario()))
    kept = without_neutral(scenario_to_dict(_wheeled()))
    assert kept["reaction_wheels"]["axes"] == AXES and kept["base_task"] == "attitude"


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"reaction_wheels": ReactionWheels(axes=[[1.0, 1.0, 0.0]])}, "reaction_wheels.axes"),
        ({"reaction_wheels": ReactionWheels(axes=[[1.0, 0.0]])}, "unit 3-vectors"),
        ({"reaction_wheels": ReactionWheels(axes=AXES, max_torque=0.0)}, "max_torque"),
        ({"reaction_wheels": ReactionWheels(axes=AXES, max_speed=-1.0)}, "max_speed"),
        ({"base_task": "pose"}, "needs thrusters"),
        ({"base_task": "hover"}, "one of 'none', 'attitude', 'pose'"),
        ({"base_task": "attitude", "controller": JointPd()}, "needs controller !IoDecoupling"),
    ],
)
def test_bad_wheel_and_base_task_settings_are_refused_in_one_line(changes, message):
    with pytest.raises(ConfigError, match=message) as info:
        validate(dataclasses.replace(Scenario(), **changes))
    assert "\n" not in str(info.value)


def test_base_attitude_without_wheels_is_refused_before_simulating():
    """m = 6 outputs against the arm's 3 joints: the under-actuated rule's message."""
    with pytest.raises(ValueError, match="needs 6 outputs, the robot has 3 actuated"):
        check_scenario(validate(Scenario(base_task="attitude")))


def test_wheels_are_read_from_yaml(tmp_path):
    from ffsat_drake.config import load_scenarios

    path = tmp_path / "wheels.yaml"
    path.write_text(
        "scenario_70:\n"
        "  reaction_wheels: {axes: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], inertia: 0.05,\n"
        "                    max_torque: 1.0, max_speed: 600.0}\n"
        "  base_task: attitude\n"
    )
    scenario = load_scenarios(path)[70]
    assert scenario.reaction_wheels == ReactionWheels(axes=AXES, inertia=0.05)
    assert [t.kind for t in scenario.tasks()] == ["position", "orientation"]


# --- the wheels in the plant ---------------------------------------------------------------


def test_wheels_are_actuators_and_the_momentum_is_conserved():
    """The paper's scenario with three wheels and no base task (a redundant n = 6, m = 3), with
    torque noise on every actuator: the wheels are in u, q, v and the names, they take up
    momentum, and the system's angular momentum, wheels included, stays at its start (zero)
    to 1e-8 over the run."""
    scenario = validate(
        Scenario(
            duration=2.0,
            reaction_wheels=ReactionWheels(axes=AXES, max_torque=50.0),
            noise=dataclasses.replace(Scenario().noise, delta_u=0.5),
        )
    )
    r = simulate(scenario)
    names = ["joint1", "joint2", "joint3", "wheel_0", "wheel_1", "wheel_2"]
    assert list(r["joint_names"]) == names
    assert r["u"].shape[1] == r["u_cmd"].shape[1] == r["noise_u"].shape[1] == 6
    assert list(r["q_names"][-3:]) == [f"{n}_q" for n in names[3:]]
    assert list(r["v_names"][-3:]) == [f"{n}_w" for n in names[3:]]
    K = len(r["t"])
    assert r["wheel_speed"].shape == r["wheel_at_limit"].shape == (K, 3)
    np.testing.assert_array_equal(r["wheel_speed"], r["v"][:, -3:])
    assert np.abs(0.05 * r["wheel_speed"]).max() > 1e-3  # they take up momentum
    assert np.abs(r["noise_u"][:, 3:]).max() > 0.1  # the noise reaches the wheels
    assert np.abs(r["momentum"] - r["momentum"][0]).max() <= 1e-8


# --- the base's attitude as a task ---------------------------------------------------------


def _closed_form(e0: np.ndarray, edot0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """e(t) of ë + K_d ė + K_p e = 0 (scalar gains, distinct real roots), per component."""
    l1, l2 = np.roots([1.0, KD, KP])
    c1 = (edot0 - l2 * e0) / (l1 - l2)
    c2 = (l1 * e0 - edot0) / (l1 - l2)
    return np.outer(np.exp(l1 * t), c1) + np.outer(np.exp(l2 * t), c2)


def test_closed_form_helper_solves_the_ode():
    """Against the state-transition matrix expm(A t) of z = [e; ė], ż = A z (SciPy)."""
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0], [-KP, -KD]])
    e0, edot0 = np.array([0.3, -0.1]), np.array([-1.0, 0.4])
    t = np.array([0.0, 0.01, 0.1, 0.7, 3.0])
    expected = np.array(
        [[(expm(A * s) @ [a, b])[0] for a, b in zip(e0, edot0, strict=True)] for s in t]
    )
    np.testing.assert_allclose(_closed_form(e0, edot0, t), expected, rtol=0, atol=1e-13)


OMEGA0 = np.array([0.2, -0.1, 0.15])  # [rad/s], the base's initial spin (world)


def _spin_base(scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    """A test part: the base starts spinning at OMEGA0, so its attitude error starts at 0 with
    the rate OMEGA0 (a real transient, about one fixed axis: there ė_R = ω exactly)."""
    plant = wiring.plant

    def spin(root) -> None:
        context = plant.GetMyMutableContextFromRoot(root)
        plant.SetFreeBodySpatialVelocity(
            context, base_body_of(plant), SpatialVelocity(OMEGA0, np.zeros(3))
        )

    wiring.initializers.append(spin)


def _parts_with_spin():
    parts = list(PARTS)
    parts.insert(parts.index(add_robot) + 1, _spin_base)
    return parts


def test_base_attitude_and_end_effector_meet_the_closed_form():
    """The paper's robot with three wheels, base_task attitude (m = 6 = n), continuous and
    noiseless, limits far above what is asked: from the base's initial spin and the end
    effector's 11 cm start, both errors follow the closed form of ë + K_d ė + K_p e = 0 from
    their initial error and rate (the base: ≤ 1e-6 rad; the end effector: ≤ 1e-6 m)."""
    r = simulate(_wheeled(duration=2.0), parts=_parts_with_spin())
    t, e, e_dot = r["t"], r["e"], r["e_dot"]
    assert list(r["task_names"][3:]) == ["base/rx", "base/ry", "base/rz"]
    np.testing.assert_allclose(e_dot[0, 3:], OMEGA0, atol=1e-12)  # the transient is real
    assert np.linalg.norm(e[0, :3]) > 0.1
    base = _closed_form(np.zeros(3), OMEGA0, t)
    assert np.abs(base).max() > 3e-3  # the base turns, and is brought back
    assert np.abs(e[:, 3:] - base).max() <= 1e-6
    assert np.abs(e[:, :3] - _closed_form(e[0, :3], e_dot[0, :3], t)).max() <= 1e-6
    assert not r["wheel_at_limit"].any()


def test_a_wheel_torque_limit_below_the_need_saturates_and_is_never_exceeded():
    """Holding the base while the arm takes up the 11 cm start asks about 12 N m of one wheel
    at t = 0: at 5 N m the command is clipped (logged), the applied torque never exceeds it,
    and the base's attitude visibly leaves the closed form (which, from rest, is zero)."""
    limit = 5.0
    r = simulate(_wheeled(wheels=ReactionWheels(axes=AXES, max_torque=limit, max_speed=1e4)))
    assert np.abs(r["u_cmd"][0, 3:]).max() > 10.0
    assert np.abs(r["u"][:, 3:]).max() <= limit
    assert r["wheel_at_limit"][0].any()
    assert np.abs(r["e"][:, 3:]).max() > 1e-3


def test_a_wheel_at_its_speed_limit_is_gated_at_the_ticks_without_a_crawl():
    """The z wheel holding the base through the start reaches a 2 rad/s limit within 0.5 s
    (sampled law, the scenario's own integrator). The gate reads the speeds sampled at the
    1 ms ticks, so the torque changes only there: the integrator takes a step per tick (a gate
    read continuously switched within every step: 238 s of wall time for these 0.5 s), and a
    wheel passes the limit by at most what one tick of the 15 N m torque adds to it relative to
    the base, τ h (1/I_w + 1/I_b) < τ h · 2/I_w (the base's axial inertia is far above the
    wheel's)."""
    wheels = ReactionWheels(axes=AXES, inertia=0.05, max_torque=15.0, max_speed=2.0)
    scenario = validate(Scenario(duration=0.5, reaction_wheels=wheels, base_task="attitude"))
    built = build_diagram(scenario)
    simulator = make_simulator(built, scenario)
    simulator.Initialize()
    simulator.AdvanceTo(scenario.duration)
    ticks = round(scenario.duration / scenario.controller.period)
    assert simulator.get_num_steps_taken() <= ticks + 2
    context = simulator.get_context()
    speeds = built.loggers["wheel_state"].FindLog(context).data()[3:]
    at_limit = built.loggers["wheel_at_limit"].FindLog(context).data()
    assert np.abs(speeds).max() >= wheels.max_speed and at_limit.any()  # it got there
    one_tick = wheels.max_torque * scenario.controller.period * 2 / wheels.inertia
    assert np.abs(speeds).max() < wheels.max_speed + one_tick


@pytest.mark.parametrize(
    "changes",
    [{"compensation": Kalman()}, {"compensation": LowPass()}, {"joint_sensor": Encoder()}],
    ids=["kalman", "lowpass", "encoders"],
)
def test_the_estimators_and_encoders_take_the_wheels_as_joints(changes):
    """The Kalman filter, the low-pass and the encoders on a wheeled plant (the wheels are
    joints to them): the loop still holds the base, sampled and noiseless, within 1e-4 rad over
    0.5 s (the free-floating base turns by 0.075 rad in that time)."""
    scenario = Scenario(duration=0.5, reaction_wheels=STRONG, base_task="attitude", **changes)
    check_scenario(validate(scenario))
    r = simulate(scenario)
    assert r["u"].shape[1] == 6
    assert np.abs(r["e"][:, 3:]).max() < 1e-4


# --- the shipped robot ---------------------------------------------------------------------


def test_the_shipped_wheeled_robot_holds_its_base():
    """``--robot paper_wheels``: the paper's nine, their noise and seeds, on the satellite with
    three orthogonal wheels and base_task attitude. Scenario 0 for 1 s: the base turns by less
    than 1e-6 rad where the free-floating one turns by degrees, and no wheel limit is met."""
    from ffsat_drake.config import load_scenarios

    paper, wheeled = load_scenarios(), load_scenarios(robot="paper_wheels")
    assert sorted(wheeled) == sorted(paper) == list(range(9))
    for i, scenario in wheeled.items():
        assert scenario.noise == paper[i].noise and scenario.seed == paper[i].seed
        assert scenario.reaction_wheels.axes == AXES and scenario.base_task == "attitude"
    r = simulate(dataclasses.replace(wheeled[0], duration=1.0))
    free = simulate(dataclasses.replace(paper[0], duration=1.0))
    turned = np.abs(r["euler_xyz"] - r["euler_xyz"][0]).max()
    assert turned < 1e-6 < 1e-2 < np.abs(free["euler_xyz"] - free["euler_xyz"][0]).max()
    assert not r["wheel_at_limit"].any()
    assert np.abs(r["u"][:, 3:]).max() <= wheeled[0].reaction_wheels.max_torque
