"""The scenario's parts (``parts``): a part of one's own, defined here alone, is added, wired,
logged and initialised by ``simulation`` without any other module knowing it; the loop checks
read the controller's period."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.primitives import Adder, ConstantVectorSource

from ffsat_drake.config import ConfigError, IoDecoupling, LowPass, UniformNoise, validate
from ffsat_drake.parts import PARTS, add_delay
from ffsat_drake.plant import joint_position_indices
from ffsat_drake.simulation import build_diagram, simulate


@dataclasses.dataclass
class ToyBias:
    """A toy joint sensor: a constant bias [rad] on the first joint's measured angle."""

    bias: float = 0.0


def add_toy_bias(config: ToyBias):
    """The toy sensor's part: adds its two systems after the base sensor, logs the bias it adds
    as ``noise_toy`` and sets the bias only after seeding (a parameter: seeding resets it)."""

    def part(scenario, *, builder, wiring):
        plant = wiring.plant
        nx = plant.num_multibody_states()
        source = builder.AddNamedSystem("toy_bias", ConstantVectorSource(np.zeros(nx)))
        adder = builder.AddNamedSystem("toy_adder", Adder(2, nx))
        builder.Connect(wiring.measured_state, adder.get_input_port(0))
        builder.Connect(source.get_output_port(), adder.get_input_port(1))
        wiring.measured_state = adder.get_output_port()
        wiring.log("toy", source.get_output_port(), lambda samples: {"noise_toy": samples})
        bias = np.zeros(nx)
        bias[joint_position_indices(plant)[0]] = config.bias

        def set_bias(root):
            source.get_mutable_source_value(source.GetMyMutableContextFromRoot(root)).set_value(
                bias
            )

        wiring.initializers.append(set_bias)

    return part


def _with_toy(config: ToyBias) -> list:
    parts = list(PARTS)
    parts.insert(parts.index(add_delay), add_toy_bias(config))
    return parts


@pytest.fixture(scope="module")
def stiff(paper):
    """Scenario 0 (no noise) with a fast loop (double pole at -10 1/s: settled in 1 s)."""
    controller = IoDecoupling(kp=np.array(100.0), kd=np.array(20.0))
    return dataclasses.replace(paper[0], controller=controller, duration=1.0)


def test_a_toy_sensor_of_zero_bias_changes_nothing(stiff):
    """Inserted, with a zero bias: every array as without it (no noise stream moved)."""
    plain = simulate(stiff)
    toy = simulate(stiff, parts=_with_toy(ToyBias(0.0)))
    assert set(toy) - set(plain) == {"noise_toy"}
    for key in plain.keys() - {"meta"}:
        np.testing.assert_array_equal(toy[key], plain[key], err_msg=key)
    np.testing.assert_array_equal(toy["noise_toy"], 0.0)


def test_the_toy_sensor_is_wired_logged_and_initialised(stiff):
    """With a bias δ on joint 1's measured angle the controller drives the *measured* output to
    y_d, so the true end effector settles off the path by y(q) - y(q + δ e_1) (forward
    kinematics at the final state, computed here from the plant alone); the log holds δ from
    t = 0 (the initialiser ran after seeding, which resets the parameter to zero)."""
    delta = 1e-3
    plain = simulate(stiff)
    toy = simulate(stiff, parts=_with_toy(ToyBias(delta)))
    built = build_diagram(stiff)
    plant = built.plant
    joint = joint_position_indices(plant)[0]
    expected_log = np.zeros(plant.num_multibody_states())
    expected_log[joint] = delta
    np.testing.assert_array_equal(toy["noise_toy"], np.tile(expected_log, (len(toy["t"]), 1)))
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(stiff.robot.end_effectors[0].frame)
    q = np.concatenate([toy["q"][-1], toy["v"][-1]])
    plant.SetPositionsAndVelocities(context, q)
    y_true = frame.CalcPoseInWorld(context).translation()
    shifted = toy["q"][-1].copy()
    shifted[joint] += delta
    plant.SetPositions(context, shifted)
    y_seen = frame.CalcPoseInWorld(context).translation()
    offset = toy["e"][-1] - plain["e"][-1]
    assert np.linalg.norm(y_true - y_seen) > 1e-4  # the bias moves the end effector
    np.testing.assert_allclose(offset, y_true - y_seen, rtol=0.02, atol=1e-6)


def _lowpass_scenario(paper, *, control_period: float, noise_period: float):
    return dataclasses.replace(
        paper[0],
        controller=IoDecoupling(period=control_period),
        noise=UniformNoise(period=noise_period),
        compensation=LowPass(cutoff=1e6),  # α = 1 - exp(-ω_c h) ≈ 1: all but unfiltered
    )


def test_the_sampled_loop_check_reads_the_control_period(paper):
    """The paper's Kd = 50 1/s held over h: the rate mode's multiplier is about 1 - Kd h, out of
    the unit circle for Kd h > 2 (h = 50 ms: -1.5), well inside for h = 1 ms. The check reads
    the controller's period, whatever the noise's."""
    with pytest.raises(ConfigError, match=r"compensation\.cutoff"):
        validate(_lowpass_scenario(paper, control_period=0.05, noise_period=1e-3))
    validate(_lowpass_scenario(paper, control_period=1e-3, noise_period=0.05))
