"""Joint encoders (``sensors.JointEncoders``): the readings against numpy's floor of the true
angles (Drake's RotaryEncoders counts whole ticks: the error lies in (-1, 0] tick, shifted by the
calibration offset), the differentiated rate against the backward difference of the logged
readings, the measured rate's noise within δ1; and the configuration."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ffsat_drake.campaigns.plan import run_key
from ffsat_drake.config import ConfigError, Encoder, load_scenarios, validate
from ffsat_drake.plant import joint_position_indices, joint_velocity_indices
from ffsat_drake.simulation import make_robot_plant, simulate

TICKS = 4096
TICK = 2 * np.pi / TICKS


def _run(base, **encoder):
    s = dataclasses.replace(
        base,
        duration=0.2,
        log_period=1e-3,
        joint_sensor=Encoder(ticks_per_revolution=TICKS, **encoder),
    )
    r = simulate(validate(s))
    plant = make_robot_plant(s)
    return r, joint_position_indices(plant), joint_velocity_indices(plant)


@pytest.mark.parametrize("offset", [0.0, 3e-3])
def test_readings_are_whole_ticks_of_the_true_angle(paper, offset):
    r, q_r, _ = _run(paper[4], offset=offset)
    true = r["q"][:, q_r]
    expected = np.floor((true - offset) / TICK) * TICK - true  # numpy, not Drake
    assert np.abs(r["noise_q"] - expected).max() <= 1e-12
    assert (r["noise_q"] > -TICK - offset - 1e-12).all() and (r["noise_q"] <= -offset + 1e-12).all()
    assert np.ptp(r["noise_q"]) > 0.5 * TICK  # the readings do move through the ticks


def test_measured_rate_keeps_the_table_1_noise(paper):
    r, _, _ = _run(paper[4], velocity="measured")
    delta_v = paper[4].noise.delta_v
    assert np.abs(r["noise_v"]).max() <= delta_v and np.abs(r["noise_v"]).max() > 0.9 * delta_v


def test_differentiated_rate_is_the_backward_difference_of_the_readings(paper):
    """At a tick the controller reads (q̃(t - T) - q̃(t - 2T)) / T: the logged rate equals that
    difference of the logged readings (period 1 ms); zero until two readings exist. Its noise
    reaches a tick per period (1.5 rad/s at 12 bits): far beyond Table 1's δ1 = 1e-3."""
    r, q_r, v_r = _run(paper[0], velocity="differentiated")
    readings = r["q"][:, q_r] + r["noise_q"]
    rates = r["v"][:, v_r] + r["noise_v"]
    T = paper[0].controller.period
    assert np.abs(rates[2:] - (readings[1:-1] - readings[:-2]) / T).max() <= 1e-9
    assert np.array_equal(rates[:2], np.zeros_like(rates[:2]))
    assert np.abs(r["noise_v"]).max() == pytest.approx(TICK / T, rel=0.05)


def test_yaml_and_bad_values(tmp_path):
    path = tmp_path / "sensors.yaml"
    path.write_text(
        "scenario_40:\n  joint_sensor: !Encoder {ticks_per_revolution: 1024, offset: 0.001, "
        "velocity: differentiated}\n",
        encoding="utf-8",
    )
    sensor = load_scenarios(path)[40].joint_sensor
    assert sensor == Encoder(ticks_per_revolution=1024, offset=0.001, velocity="differentiated")
    for text, message in (
        ("{ticks_per_revolution: 0}", "ticks_per_revolution = 0: must be an integer >= 1"),
        (
            "{velocity: filtered}",
            "velocity = 'filtered': must be one of 'measured', 'differentiated'",
        ),
    ):
        path.write_text(f"scenario_40:\n  joint_sensor: !Encoder {text}\n", encoding="utf-8")
        with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
            load_scenarios(path)


def test_the_paper_sensor_leaves_the_run_key(paper):
    """The default (``!AdditiveNoise``) is left out of a run's identity: campaigns begun before
    sensors existed resume; an encoder is a new run."""
    s = paper[4]
    assert run_key(dataclasses.replace(s, joint_sensor=Encoder())) != run_key(s)
    from ffsat_drake.config import scenario_to_dict

    assert scenario_to_dict(s)["joint_sensor"] == {}
