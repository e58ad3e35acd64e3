"""Defaults once: every system built from a configuration dataclass takes its settings from it.
Each setting a system's constructor takes for a dataclass field has no default of its own (so
the two cannot disagree again), and the systems the builders make from the default dataclasses
report the dataclasses' values."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from ffsat_drake.baselines import (
    GjmRmrcController,
    GjmTransposeController,
    JointPdController,
    resolve_joint_path,
)
from ffsat_drake.builders import make_controller
from ffsat_drake.config import (
    BaseNoise,
    CircleTrajectory,
    Encoder,
    GjmRmrc,
    GjmTranspose,
    IoDecoupling,
    JointPd,
    Kalman,
    LowPass,
    OrientationTrajectory,
    ReactionWheels,
    Scenario,
    ThrusterSet,
    UniformNoise,
)
from ffsat_drake.control import gain_matrix
from ffsat_drake.estimators import JointKalmanFilter, StateLowPassFilter
from ffsat_drake.io_decoupling import InputOutputDecouplingController
from ffsat_drake.noise import make_measurement_noise, make_torque_noise
from ffsat_drake.sensors import BaseSensor, JointEncoders
from ffsat_drake.thrust_allocation import ThrustAllocation, WheelUnloading
from ffsat_drake.trajectory import CircleTrajectorySource, OrientationTrajectorySource

#: system (class or builder function) -> {its argument: (the dataclass, the field it is)}.
SETTINGS = {
    InputOutputDecouplingController: {
        "kp": (IoDecoupling, "kp"),
        "kd": (IoDecoupling, "kd"),
        "ki": (IoDecoupling, "ki"),
        "mode": (IoDecoupling, "mode"),
        "control_period": (IoDecoupling, "period"),
        "max_condition_number": (IoDecoupling, "max_condition_number"),
        "min_singular_value": (IoDecoupling, "min_singular_value"),
        "null_space": (IoDecoupling, "null_space"),
        "null_space_gain": (IoDecoupling, "null_space_gain"),
    },
    GjmRmrcController: {
        name: (GjmRmrc, name) for name in ("k", "kv", "period", "min_singular_value")
    },
    GjmTransposeController: {
        name: (GjmTranspose, name) for name in ("kp", "kd", "kv", "period", "min_singular_value")
    },
    JointPdController: {
        name: (JointPd, name) for name in ("kp", "kd", "period", "min_singular_value")
    },
    resolve_joint_path: {
        "step": (JointPd, "path_step"),
        "gain": (JointPd, "path_gain"),
        "min_singular_value": (JointPd, "min_singular_value"),
    },
    JointEncoders: {
        **{n: (Encoder, n) for n in ("ticks_per_revolution", "offset", "velocity")},
        "velocity_cutoff": (Encoder, "velocity_cutoff"),
        "delta_v": (UniformNoise, "delta_v"),
        "period": (IoDecoupling, "period"),
    },
    make_measurement_noise: {
        "delta_q": (UniformNoise, "delta_q"),
        "delta_v": (UniformNoise, "delta_v"),
        "sample_period": (UniformNoise, "period"),
    },
    make_torque_noise: {
        "delta_u": (UniformNoise, "delta_u"),
        "sample_period": (UniformNoise, "period"),
    },
    BaseSensor: {
        **{n: (BaseNoise, n) for n in ("attitude", "rate", "distribution")},
        "sample_period": (UniformNoise, "period"),
    },
    StateLowPassFilter: {"cutoff": (LowPass, "cutoff"), "period": (UniformNoise, "period")},
    JointKalmanFilter: {
        "accel_std": (Kalman, "accel_std"),
        "period": (UniformNoise, "period"),
        "delta_q": (UniformNoise, "delta_q"),
        "delta_v": (UniformNoise, "delta_v"),
        "delta_u": (UniformNoise, "delta_u"),
    },
    CircleTrajectorySource: {
        n: (CircleTrajectory, n) for n in ("radius", "omega", "center", "normal")
    },
    OrientationTrajectorySource: {n: (OrientationTrajectory, n) for n in ("rate", "axis")},
    ThrustAllocation: {"max_force": (ThrusterSet, "max_force")},
    WheelUnloading: {
        "inertia": (ReactionWheels, "inertia"),
        "max_speed": (ReactionWheels, "max_speed"),
        "above": (ThrusterSet, "unload_above"),
        "rate": (ThrusterSet, "unload_rate"),
    },
}


@pytest.mark.parametrize("system", SETTINGS, ids=lambda s: s.__name__)
def test_a_systems_settings_have_no_default_of_their_own(system):
    """Each argument that is a dataclass field exists and has no default: the value can only
    come from the dataclass (through ``builders``)."""
    parameters = inspect.signature(system).parameters
    for argument, (dataclass, name) in SETTINGS[system].items():
        assert argument in parameters, f"{system.__name__} has no argument {argument}"
        assert name in dataclass.__dataclass_fields__, f"{dataclass.__name__} has no {name}"
        default = parameters[argument].default
        assert default is inspect.Parameter.empty, (
            f"{system.__name__}({argument}={default!r}): a second default of "
            f"{dataclass.__name__}.{name}"
        )


def test_the_paper_controller_built_from_defaults_has_the_dataclass_values():
    """``builders.make_controller`` of the default Scenario: every setting IoDecoupling()
    gives, as the controller reports it (kp, kd as m x m matrices)."""
    settings, controller = IoDecoupling(), make_controller(Scenario())
    np.testing.assert_array_equal(controller.kp, gain_matrix(settings.kp))
    np.testing.assert_array_equal(controller.kd, gain_matrix(settings.kd))
    np.testing.assert_array_equal(controller.ki, settings.ki * np.eye(3))
    assert controller.mode == settings.mode == "sampled"
    assert controller.control_period == settings.period
    assert controller.max_condition_number == settings.max_condition_number


@pytest.mark.parametrize("law", [GjmRmrc, GjmTranspose, JointPd])
def test_a_baseline_built_from_defaults_has_the_dataclass_period(law):
    """A baseline of the default scenario ticks at its dataclass's period."""
    controller = make_controller(Scenario(duration=0.1, controller=law()))
    assert controller.control_period == law().period
