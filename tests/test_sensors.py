"""Joint encoders (``sensors.JointEncoders``): the readings against numpy's floor of the true
angles (Drake's RotaryEncoders counts whole ticks: the error lies in (-1, 0] tick, shifted by the
calibration offset), the differentiated rate against the backward difference of the logged
readings, the measured rate's noise within δ1; and the configuration."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ffsat_drake.builders import make_robot_plant
from ffsat_drake.campaigns.plan import run_key
from ffsat_drake.config import ConfigError, Encoder, GaussianNoise, load_scenarios, validate
from ffsat_drake.plant import joint_position_indices, joint_velocity_indices
from ffsat_drake.simulation import simulate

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


def test_filtered_rate_is_the_first_order_recursion_of_the_difference(paper):
    """With ``velocity_cutoff`` ω_c the rate read at tick k is r_k = r_(k-1) + α (d_k - r_(k-1))
    of the backward differences d_k of test_differentiated_rate_…, α = 1 - exp(-ω_c T):
    recomputed here in numpy from the logged readings (no sample of delay added)."""
    cutoff = 1000.0  # above the 516 rad/s the loop needs (test_filtered_joint_rates_...)
    r, q_r, v_r = _run(paper[0], velocity="differentiated", velocity_cutoff=cutoff)
    readings = r["q"][:, q_r] + r["noise_q"]
    rates = r["v"][:, v_r] + r["noise_v"]
    T = paper[0].controller.period
    alpha = 1.0 - np.exp(-cutoff * T)
    d = np.zeros_like(rates)
    d[2:] = (readings[1:-1] - readings[:-2]) / T
    expected = np.zeros_like(rates)
    for k in range(1, len(rates)):
        expected[k] = expected[k - 1] + alpha * (d[k] - expected[k - 1])
    assert np.abs(rates - expected).max() <= 1e-9
    assert np.abs(d).max() > 10 * np.abs(rates - expected).max()  # a real signal was filtered
    # The filter cuts the tick noise: its largest rate error is well below the unfiltered one.
    assert np.abs(r["noise_v"]).max() < 0.8 * TICK / T


def _gaussian_run(paper, sigma, *, duration=0.4):
    s = dataclasses.replace(
        paper[0],
        duration=duration,
        log_period=1e-3,
        joint_sensor=GaussianNoise(sigma_q=sigma, sigma_v=2 * sigma),
    )
    return simulate(validate(s))


def test_gaussian_joint_noise_has_its_sigma_and_is_not_uniform(paper):
    """Logged every period (one fresh draw per sample: noise.RandomNoise), N = 400 × 3 samples
    per quantity. The sample σ is within 5 standard errors (σ/√(2N), 2 %) of the set σ, the
    mean within 5 σ/√N, and the kurtosis near 3 (standard error √(24/N) = 0.14), far from the
    uniform's 1.8."""
    sigma = 1e-3
    r = _gaussian_run(paper, sigma)
    for noise, s in ((r["noise_q"][1:], sigma), (r["noise_v"][1:], 2 * sigma)):
        n = noise.size
        assert abs(noise.std() / s - 1) < 5 / np.sqrt(2 * n)
        assert abs(noise.mean()) < 5 * s / np.sqrt(n)
        kurtosis = ((noise - noise.mean()) ** 4).mean() / noise.var() ** 2
        assert abs(kurtosis - 3) < 5 * np.sqrt(24 / n)


def test_gaussian_sensor_config(tmp_path, paper):
    path = tmp_path / "gauss.yaml"
    path.write_text("scenario_41:\n  joint_sensor: !GaussianNoise {sigma_q: 1.0e-4}\n", "utf-8")
    assert load_scenarios(path)[41].joint_sensor == GaussianNoise(sigma_q=1e-4, sigma_v=0.0)
    with pytest.raises(ConfigError, match=r"joint_sensor.sigma_v = -1.0: must be a finite number"):
        validate(dataclasses.replace(paper[0], joint_sensor=GaussianNoise(sigma_v=-1.0)))
    assert run_key(dataclasses.replace(paper[0], joint_sensor=GaussianNoise())) != run_key(paper[0])


def test_the_rate_filter_model_is_stable_wherever_the_continuous_loop_is():
    """With the whole rate filtered (G = I, no amplification) the continuous loop's polynomial
    s³ + ω_c s² + (K_d ω_c + K_p) s + K_p ω_c is Hurwitz for every ω_c > 0 (Routh:
    ω_c (K_d ω_c + K_p) > K_p ω_c); the sampled model agrees from 1 to 10⁴ rad/s. With the
    base's recoil amplifying the lag (G = 7.2, the paper's robot at its initial pose) it is not.
    """
    from ffsat_drake.loop_analysis import joint_rate_filter_is_stable as stable

    gains = {"kp": 10.0, "kd": 50.0, "period": 1e-3}
    for cutoff in np.logspace(0, 4, 41):
        assert stable(cutoff=cutoff, amplification=np.eye(3), **gains)
    assert not stable(cutoff=200.0, amplification=7.2, **gains)
    assert stable(cutoff=0.0, amplification=7.2, **gains)  # the unfiltered difference


@pytest.mark.slow
def test_filtered_joint_rates_destabilise_the_loop_below_the_models_cutoff(paper, tmp_path):
    """The model (``loop_analysis.joint_rate_filter_is_stable`` with the robot's G) puts the
    paper robot's boundary at 516 rad/s; simulated without noise (24-bit encoders, a 1000 N m
    limit so that a diverging loop saturates instead of crawling), 300 rad/s oscillates at
    metres per second with the torque at its limit, 900 rad/s settles to micrometres per second.
    The run CLI refuses the unstable cut-off with one line, before simulating."""
    from ffsat_drake import run as R
    from ffsat_drake.gjm import GeneralizedJacobian
    from ffsat_drake.loop_analysis import smallest_stable_joint_rate_cutoff

    plant = make_robot_plant(paper[0])
    G = GeneralizedJacobian(plant).rate_amplification(plant.CreateDefaultContext())
    least = smallest_stable_joint_rate_cutoff(kp=10.0, kd=50.0, period=1e-3, amplification=G)
    assert 300 < least < 900
    fast = {}
    for cutoff in (300.0, 900.0):
        sensor = Encoder(ticks_per_revolution=2**24, velocity="differentiated",
                         velocity_cutoff=cutoff)  # fmt: skip
        changes = {"duration": 2.0, "log_period": 1e-3, "torque_limit": 1000.0}
        r = simulate(validate(dataclasses.replace(paper[0], joint_sensor=sensor, **changes)))
        late = r["t"] >= 1.0
        fit = np.polynomial.polynomial.polyfit(r["t"][late], r["e_dot"][late], 2)
        slow = np.polynomial.polynomial.polyval(r["t"][late], fit).T
        fast[cutoff] = np.abs(r["e_dot"][late] - slow).max()
        if cutoff == 300.0:
            assert np.abs(r["u"]).max() == pytest.approx(1000.0)
    assert fast[300.0] > 1.0 and fast[900.0] < 1e-3, fast
    config = tmp_path / "filtered.yaml"
    config.write_text(
        "scenario_70:\n  description: filtered rates\n"
        "  joint_sensor: !Encoder {velocity: differentiated, velocity_cutoff: 300.0}\n"
    )
    code = R.main(["--config", str(config), "--scenarios", "70", "--out", str(tmp_path / "o")])
    assert code == 2 and not (tmp_path / "o").exists()
