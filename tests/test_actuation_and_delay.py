"""The measurement delay (Drake's ``DiscreteTimeDelay``) and the torque limit (Drake's
``Saturation``), two of the disturbances the paper names but does not model: each checked
against its definition, and neither changing a run's identity while it is off."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.primitives import LogVectorOutput

from ffsat_drake.campaigns.plan import run_key
from ffsat_drake.config import ConfigError, scenario_to_dict, validate
from ffsat_drake.control import SingularityError
from ffsat_drake.loop_analysis import delay_margin
from ffsat_drake.model_files import model_digest
from ffsat_drake.simulation import build_diagram, make_simulator, simulate


def _delay_logs(scenario):
    """The delay's input (the noisy measurement) and output, logged every control period."""

    def extras(builder, handles):
        systems = {s.get_name(): s for s in builder.GetSystems()}
        measured = next(
            s for s in builder.GetSystems()
            if s.HasOutputPort("noisy_signal") and s.GetOutputPort("noisy_signal").size() == 19
        )  # fmt: skip
        period = scenario.controller.period
        handles.loggers["delay_in"] = LogVectorOutput(
            measured.GetOutputPort("noisy_signal"), builder, publish_period=period
        )
        handles.loggers["delay_out"] = LogVectorOutput(
            systems["measurement_delay"].get_output_port(), builder, publish_period=period
        )

    built = build_diagram(scenario, add_extras=extras)
    simulator = make_simulator(built, scenario)
    simulator.Initialize()
    simulator.AdvanceTo(scenario.duration)
    context = simulator.get_context()
    log_in = built.loggers["delay_in"].FindLog(context).data().T
    log_out = built.loggers["delay_out"].FindLog(context).data().T
    return log_in, log_out, built


@pytest.mark.parametrize("k", [1, 3])
def test_delay_is_the_measurement_shifted_by_k_periods(paper, k):
    """Noiseless: what the controller reads at tick n is exactly the measurement of tick n - k
    (and, for the first k ticks, the state at rest before t = 0). With Table 1's noise the base
    channels (never noisy) are shifted exactly too."""
    scenario = validate(dataclasses.replace(paper[0], duration=0.03, measurement_delay=k))
    measured, delayed, built = _delay_logs(scenario)
    assert np.array_equal(delayed[k:], measured[:-k])
    assert np.array_equal(delayed[:k], np.tile(measured[0], (k, 1)))  # x(0), noiseless
    assert not np.array_equal(delayed[1:], measured[1:])  # it is a delay, not a copy
    noisy = validate(dataclasses.replace(paper[4], duration=0.03, measurement_delay=k))
    measured, delayed, built = _delay_logs(noisy)
    base = [i for i in range(19) if i not in (7, 8, 9, 16, 17, 18)]  # joint q, v: noisy
    assert np.array_equal(delayed[k:, base], measured[:-k, base])


@pytest.mark.slow
def test_delay_slows_the_loop_but_keeps_momentum(paper):
    s = dataclasses.replace(paper[0], duration=3.0)
    plain = simulate(validate(s))
    delayed = simulate(validate(dataclasses.replace(s, measurement_delay=10)))
    e_plain, e_delayed = (np.linalg.norm(r["e"], axis=1) for r in (plain, delayed))
    assert not np.allclose(e_plain, e_delayed)
    assert np.abs(delayed["momentum"] - delayed["momentum"][0]).max() < 1e-9


def _sampled_loop_with_delay(kp: float, kd: float, h: float, k: int) -> np.ndarray:
    """The decoupled loop of one output as the controller samples it (numpy, the test's own
    model): ÿ = v held over each period h from tick n, v_n = -K_p y_(n-k) - K_d ẏ_(n-k). State
    [y_n, ẏ_n, y_(n-1), ..., y_(n-k), ẏ_(n-1), ..., ẏ_(n-k)]; returns its transition matrix."""
    n = 2 + 2 * k
    iy = [0, *range(2, 2 + k)]  # y_n, y_(n-1), ...
    iv = [1, *range(2 + k, 2 + 2 * k)]
    eye = np.eye(n)
    v = -kp * eye[iy[k]] - kd * eye[iv[k]]
    A = np.zeros((n, n))
    A[0] = eye[0] + h * eye[1] + 0.5 * h * h * v
    A[1] = eye[1] + h * v
    for j in range(1, k + 1):
        A[iy[j]], A[iv[j]] = eye[iy[j - 1]], eye[iv[j - 1]]
    return A


def _oscillation_rate(kp, kd, h, k) -> float:
    """Growth rate [1/s] of the loop's fast oscillatory pair (near K_d rad/s; for the delays near
    the margin, where the pair exists)."""
    s = np.log(np.linalg.eigvals(_sampled_loop_with_delay(kp, kd, h, k)).astype(complex)) / h
    return float(s[np.argmin(np.abs(np.abs(s.imag) - kd))].real)


@pytest.mark.slow
def test_the_loop_stops_tracking_at_its_delay_margin(paper):
    """Where a delay makes the paper's loop unstable, from its gains alone. The continuous loop
    L(s) = (K_d s + K_p) e^(-sτ) / s² crosses |L| = 1 at ω² = (K_d² + √(K_d⁴ + 4 K_p²)) / 2
    with phase margin atan(K_d ω / K_p): at K_p = 10, K_d = 50 that is 89.8° at 50.0 rad/s, a
    delay margin of 31.3 ms; the hold adds half a period, so k = 30 periods of 1 ms are stable
    and 31 are not. The test's own sampled model agrees (its fast pair crosses the unit circle
    between 30 and 31). Simulated without noise: at k = 30 that pair decays at the model's rate
    (-0.63 1/s; measured -0.53, the plant's hold not exactly the model's), at k = 33 (model
    +1.43 1/s) the loop diverges to its dynamic singularity within seconds."""
    kp, kd, h = paper[0].controller.kp, paper[0].controller.kd, paper[0].controller.period
    margin = delay_margin(kp=kp, kd=kd, period=h)
    assert margin == pytest.approx(0.0308, abs=5e-5)  # atan(250) = 1.5668 rad at 50.0 rad/s, - h/2
    assert 30 * h < margin < 31 * h
    assert _oscillation_rate(kp, kd, h, 30) < 0 < _oscillation_rate(kp, kd, h, 31)
    # The other gains' margins agree with the sampled model likewise (the first unstable k).
    for gains in ((4.0, 4.0), (10.0, 10.0), (100.0, 20.0)):
        k = int(delay_margin(kp=gains[0], kd=gains[1], period=h) / h)
        assert _oscillation_rate(*gains, h, k) < 0 < _oscillation_rate(*gains, h, k + 1), gains
    assert delay_margin(kp=[10.0, 4.0], kd=[50.0, 4.0], period=h) == margin  # the smaller

    stable = simulate(validate(dataclasses.replace(
        paper[0], duration=8.0, measurement_delay=30, log_period=1e-3)))  # fmt: skip
    t, e_dot = stable["t"], stable["e_dot"]
    amplitude = []  # of e_dot's fast part: what a quadratic fit per second leaves
    for start in (2, 7):
        m = (t >= start) & (t < start + 1)
        fit = np.polynomial.polynomial.polyfit(t[m], e_dot[m], 2)
        amplitude.append(np.abs(e_dot[m] - np.polynomial.polynomial.polyval(t[m], fit).T).max())
    rate = np.log(amplitude[1] / amplitude[0]) / 5.0
    assert rate == pytest.approx(_oscillation_rate(kp, kd, h, 30), abs=0.25)
    with pytest.raises(SingularityError, match="dynamic singularity"):
        simulate(validate(dataclasses.replace(paper[0], duration=6.0, measurement_delay=33)))


def test_torque_limit_holds_and_u_is_what_was_applied(paper):
    """Scenario 6 (torque noise 1e-2 on top of state noise) with a 0.5 N m limit: every applied
    torque within ±0.5 (the start needs ~10 N m, so the limit is reached), commanded torques
    beyond it, momentum and COM still conserved (the limit is internal)."""
    scenario = validate(dataclasses.replace(paper[6], duration=1.0, torque_limit=0.5))
    r = simulate(scenario)
    assert np.abs(r["u"]).max() == 0.5
    assert np.abs(r["u_cmd"]).max() > 2.0
    inside = np.abs(r["u_cmd"] + r["noise_u"]) < 0.5
    assert np.array_equal(r["u"][inside], (r["u_cmd"] + r["noise_u"])[inside])
    assert np.abs(r["momentum"] - r["momentum"][0]).max() < 1e-9
    assert np.abs(r["com"] - r["com"][0]).max() < 1e-9


def test_off_leaves_the_run_key(paper):
    """While off (0), the two fields are left out of the run's identity, so campaigns begun
    before they existed resume; on, they change it. (So are the later fields, all off here.)"""
    import hashlib
    import json

    s = paper[4]
    data = scenario_to_dict(s)
    for name in ("description", "measurement_delay", "torque_limit", "joint_sensor"):
        data.pop(name)
    for name in ("base_sensor", "payload", "model_error", "reaction_wheels", "base_task"):
        data.pop(name)
    for name in ("thrusters", "target", "capture", "identification", "trajectory_start"):
        data.pop(name)
    data["controller"].pop("ki")
    data["robot"]["model_file"] = f"sha256:{model_digest(None)}"  # its bytes (test_model_files)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    assert run_key(s) == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert run_key(dataclasses.replace(s, torque_limit=1.0)) != run_key(s)
    assert run_key(dataclasses.replace(s, measurement_delay=1)) != run_key(s)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"measurement_delay": -1}, "measurement_delay = -1: must be an integer >= 0"),
        ({"measurement_delay": 1.5}, "measurement_delay = 1.5: must be an integer >= 0"),
        ({"torque_limit": -2.0}, "torque_limit = -2.0: must be a finite number >= 0"),
    ],
)
def test_bad_values(paper, changes, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        validate(dataclasses.replace(paper[0], **changes))
