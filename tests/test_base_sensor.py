"""Base sensing (``sensors.BaseSensor``, ``Scenario.base_sensor``): the measured attitude and rate
against scipy's rotations (an independent implementation of R̃ = R exp([δθ]×) and of the gyro
chain), the other entries untouched, the errors' statistics, and the configuration."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from scipy.spatial.transform import Rotation

from ffsat_drake.builders import make_robot_plant
from ffsat_drake.campaigns.plan import run_key
from ffsat_drake.config import (
    BaseNoise,
    ConfigError,
    TrueBaseState,
    load_scenarios,
    scenario_to_dict,
    validate,
    without_neutral,
)
from ffsat_drake.noise import seed_context
from ffsat_drake.plant import base_body_of
from ffsat_drake.sensors import BaseSensor
from ffsat_drake.simulation import simulate


def _measure(plant, x, *, attitude, rate, distribution, seed):
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(x))
    sensor = builder.AddSystem(
        BaseSensor(
            plant=plant,
            attitude=attitude,
            rate=rate,
            distribution=distribution,
            sample_period=1e-3,
        )
    )
    builder.Connect(source.get_output_port(), sensor.GetInputPort("signal"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    seed_context(diagram, context, seed)
    sensor_context = sensor.GetMyContextFromRoot(context)
    return (
        sensor.GetOutputPort("noisy_signal").Eval(sensor_context),
        sensor.GetOutputPort("noise").Eval(sensor_context),
    )


@pytest.mark.parametrize("seed", range(5))
def test_measured_attitude_and_rate_match_scipy(paper, seed):
    """At a random base attitude and twist and random joint states: R̃_WB = R_WB Exp(δθ_B) and
    ω̃_W = R̃_WB (R_WBᵀ ω_W + δω_B), computed with scipy (≤ 1e-12); every other entry equal."""
    plant = make_robot_plant(paper[0])
    base = base_body_of(plant)
    rng = np.random.default_rng(seed)
    nq, nx = plant.num_positions(), plant.num_multibody_states()
    x = rng.normal(size=nx)
    iq = base.floating_positions_start() + np.arange(4)
    iw = nq + base.floating_velocities_start_in_v() + np.arange(3)
    x[iq] /= np.linalg.norm(x[iq])
    measured, noise = _measure(
        plant, x, attitude=0.3, rate=0.2, distribution="gaussian", seed=100 + seed
    )
    assert noise.shape == (6,) and np.abs(noise).min() > 0
    w, xyz = x[iq[0]], x[iq[1:]]
    R = Rotation.from_quat([*xyz, w])  # scipy: scalar last
    R_measured = R * Rotation.from_rotvec(noise[:3])
    q = measured[iq]
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-14)
    got = Rotation.from_quat([*q[1:], q[0]])
    assert np.abs(got.as_matrix() - R_measured.as_matrix()).max() <= 1e-12
    expected_w = R_measured.as_matrix() @ (R.as_matrix().T @ x[iw] + noise[3:])
    assert np.abs(measured[iw] - expected_w).max() <= 1e-12
    rest = np.setdiff1d(np.arange(nx), np.concatenate([iq, iw]))
    assert np.array_equal(measured[rest], x[rest])


def test_errors_in_a_run_have_their_distribution(paper):
    """Logged every period (a fresh draw each), N = 300 × 3 per quantity: gaussian σ within 5
    standard errors (σ/√(2N)); uniform bounded by ±a and its σ = a/√3 likewise."""
    for distribution in ("gaussian", "uniform"):
        s = dataclasses.replace(
            paper[0],
            duration=0.3,
            log_period=1e-3,
            base_sensor=BaseNoise(attitude=1e-4, rate=2e-5, distribution=distribution),
        )
        r = simulate(validate(s))
        for errors, a in ((r["noise_base"][1:, :3], 1e-4), (r["noise_base"][1:, 3:], 2e-5)):
            sigma = a if distribution == "gaussian" else a / np.sqrt(3)
            assert abs(errors.std() / sigma - 1) < 5 / np.sqrt(2 * errors.size)
            if distribution == "uniform":
                assert np.abs(errors).max() <= a
        # The true state is untouched: momentum and COM are conserved as without the sensor.
        assert np.abs(r["momentum"] - r["momentum"][0]).max() < 1e-9
        assert np.abs(r["com"] - r["com"][0]).max() < 1e-9


def test_config(tmp_path, paper):
    path = tmp_path / "base.yaml"
    path.write_text(
        "scenario_42:\n  base_sensor: !BaseNoise {attitude: 1.0e-4, rate: 1.0e-5, "
        "distribution: uniform}\n",
        "utf-8",
    )
    s = load_scenarios(path)[42]
    assert s.base_sensor == BaseNoise(attitude=1e-4, rate=1e-5, distribution="uniform")
    # The paper's true base state is left out of a run's identity (campaigns begun before it
    # resume); a sensor is a new run.
    assert "base_sensor" not in without_neutral(scenario_to_dict(paper[4]))
    assert run_key(s) != run_key(dataclasses.replace(s, base_sensor=TrueBaseState()))
    for change, message in (
        ({"attitude": -1.0}, "base_sensor.attitude = -1.0: must be a finite number >= 0"),
        ({"distribution": "cauchy"}, "base_sensor.distribution = 'cauchy': must be one of"),
    ):
        with pytest.raises(ConfigError, match=message):
            validate(dataclasses.replace(s, base_sensor=BaseNoise(**change)))
