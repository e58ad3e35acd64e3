"""Uniform noise (section 6): bounds, statistics, holding, exact pass-through, stream
independence, seeding and the initial state surviving it.

Statistical tolerances are derived from the sample size N and written next to each check; every
check uses k = 5 standard deviations (two-sided normal tail 5.7e-7 per check), so the whole file
(a few hundred checks) fails falsely with probability < 1e-3 — and never in practice, since the
seeds are fixed (the tolerances are what makes the checks meaningful for any seed).
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from ffsat_drake.noise import (
    MAX_SEED,
    RandomNoise,
    make_measurement_noise,
    make_torque_noise,
    seed_context,
)
from ffsat_drake.plant import (
    JOINT_NAMES,
    add_satellite,
    joint_state_indices,
    make_satellite_plant,
    set_default_joint_positions,
)

N = 20000  # samples per channel
K = 5.0  # standard deviations for every statistical tolerance
# The Scenario default (robot.initial_joint_positions).
INITIAL_JOINT_POSITIONS = {"joint1": 0.6, "joint2": -1.0, "joint3": -0.3}


def simulate_noise(noise: RandomNoise, signal, *, seed, n_samples=N, log_period=None):
    """Runs ``noise`` fed with the constant ``signal``; logs both outputs every ``log_period``
    (default: the sample period) from t = 0 and returns (t, noise, noisy_signal), one row per
    sample."""
    log_period = log_period or noise.sample_period
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(np.asarray(signal, dtype=float)))
    builder.AddSystem(noise)
    builder.Connect(source.get_output_port(), noise.GetInputPort("signal"))
    noise_log = LogVectorOutput(noise.GetOutputPort("noise"), builder, log_period)
    noisy_log = LogVectorOutput(noise.GetOutputPort("noisy_signal"), builder, log_period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    seed_context(diagram, context, seed)
    # Logs at t = 0, p, ..., (n - 1) p; stopping half a period later avoids a tie at the end.
    simulator.AdvanceTo((n_samples - 0.5) * log_period)
    t = noise_log.FindLog(context).sample_times()
    assert len(t) == n_samples
    return t, noise_log.FindLog(context).data().T, noisy_log.FindLog(context).data().T


def check_uniform_channel(samples, a):
    """The checks of one channel of N i.i.d. U[-a, a] samples."""
    n = len(samples)
    assert np.all(samples >= -a) and np.all(samples <= a)
    # Range: P(min > -a + t) = (1 - t / 2a)^n <= exp(-n t / 2a); t = 2a ln(1e6) / n = 27.6 a / n
    # makes that 1e-6 (same for the max). N = 20000: t = 1.4e-3 a.
    t = 2 * a * math.log(1e6) / n
    assert samples.min() < -a + t and samples.max() > a - t
    # Mean: sigma / sqrt(n), sigma^2 = a^2 / 3. N = 20000: 5 * 4.1e-3 a = 0.020 a.
    assert abs(samples.mean()) < K * a / math.sqrt(3 * n)
    # Variance: Var(s^2) ~ (mu4 - sigma^4) / n, mu4 = a^4 / 5, sigma^4 = a^4 / 9, so
    # sd(s^2) = a^2 sqrt(4 / (45 n)). N = 20000: 5 * 2.1e-3 a^2 = 0.011 a^2 (3.2 % of a^2 / 3).
    assert abs(samples.var(ddof=1) - a**2 / 3) < K * a**2 * math.sqrt(4 / (45 * n))
    # Fresh draw every sample: lag-1 autocorrelation ~ N(0, 1/n). N = 20000: 5 / 141 = 0.035.
    z = samples - samples.mean()
    assert abs(np.dot(z[1:], z[:-1]) / np.dot(z, z)) < K / math.sqrt(n)


def test_uniform_noise_statistics():
    a = {0: 1.0, 2: 1e-3, 3: 0.0, 5: 2.5, 6: 1e-4}  # channel -> amplitude; 3 has amplitude 0
    size = 8  # channels 1, 4, 7 get no noise
    noise = RandomNoise(size=size, channels=list(a), amplitudes=list(a.values()))
    signal = np.random.default_rng(0).normal(size=size)
    _, n, y = simulate_noise(noise, signal, seed=7)
    assert n.shape == (N, size)
    np.testing.assert_array_equal(y, signal + n)  # the same floating-point sum the Adder does
    noisy = [c for c, amplitude in a.items() if amplitude > 0]
    for c in noisy:
        check_uniform_channel(n[:, c], a[c])
    # Not a channel, or amplitude 0: exactly +0.0, and the signal passes unchanged.
    for c in (1, 3, 4, 7):
        assert np.all(n[:, c] == 0.0) and not np.any(np.signbit(n[:, c]))
        assert np.array_equal(y[:, c], np.full(N, signal[c]))
    # Channels uncorrelated: sample correlation of independent channels ~ N(0, 1/N);
    # |r| < 5 / sqrt(N) = 0.035.
    r = np.corrcoef(n[:, noisy].T)
    assert np.all(np.abs(r[np.triu_indices(len(noisy), 1)]) < K / math.sqrt(N))


def test_measurement_and_torque_noise_channels():
    plant = make_satellite_plant()
    delta_q, delta_v = 1e-2, 1e-3  # scenario 4
    measurement = make_measurement_noise(
        plant, delta_q=delta_q, delta_v=delta_v, sample_period=1e-3
    )
    nx = plant.num_multibody_states()
    assert measurement.get_name() == "measurement_noise"
    assert measurement.GetInputPort("signal").size() == nx == 19
    assert measurement.GetOutputPort("noisy_signal").size() == nx
    assert measurement.GetOutputPort("noise").size() == nx
    joints = joint_state_indices(plant)
    assert measurement.channels == tuple(joints)
    names = plant.GetStateNames(add_model_instance_prefix=False)
    assert [names[i] for i in joints] == [f"{j}_{s}" for s in "qw" for j in JOINT_NAMES]
    x = np.random.default_rng(1).normal(size=nx)
    _, n, y = simulate_noise(measurement, x, seed=11)
    for c, a in zip(joints, [delta_q] * 3 + [delta_v] * 3, strict=True):
        check_uniform_channel(n[:, c], a)
    base = np.setdiff1d(np.arange(nx), joints)  # quaternion, position, spatial velocity
    assert len(base) == 13
    assert np.all(n[:, base] == 0.0)
    assert np.array_equal(y[:, base], np.tile(x[base], (N, 1)))  # q_b, v_b untouched, bitwise

    torque = make_torque_noise(plant, delta_u=1e-2, sample_period=1e-3)
    assert torque.get_name() == "torque_noise"
    assert torque.GetInputPort("signal").size() == plant.num_actuators() == 3
    assert torque.channels == (0, 1, 2) and torque.amplitudes == (1e-2,) * 3
    _, n, _ = simulate_noise(torque, np.zeros(3), seed=12)
    for c in range(3):
        check_uniform_channel(n[:, c], 1e-2)


def test_inner_systems_named():
    noise = RandomNoise(size=4, channels=[1, 2], amplitudes=[1.0, 2.0], sample_period=0.01)
    assert [s.get_name() for s in noise.GetSystems()] == ["random_source", "noise_map", "adder"]
    assert noise.get_name() == "uniform_noise"
    assert noise.random_source().get_output_port(0).size() == 2
    assert noise.sample_period == 0.01
    assert noise.get_signal_input_port().get_name() == "signal"
    assert noise.get_noisy_signal_output_port().get_name() == "noisy_signal"
    assert noise.get_noise_output_port().get_name() == "noise"


def test_samples_held_between_sample_times():
    # Powers of two, so log times and sample times coincide exactly in floating point.
    h = 2.0**-8
    per = 4  # log samples per noise sample
    noise = RandomNoise(size=2, channels=[0, 1], amplitudes=[1.0, 3.0], sample_period=h)
    t, n, _ = simulate_noise(noise, np.zeros(2), seed=3, n_samples=401, log_period=h / per)
    np.testing.assert_array_equal(t, np.arange(401) * h / per)
    # A log at time t sees the draw made at the last sample time strictly before t (the value at
    # t = 0 is the one seeding sets). So the logs at k h + h/4, + h/2, + 3h/4, (k + 1) h agree.
    held = n[1:].reshape(-1, per, 2)  # rows 1..4, 5..8, ...
    assert np.all(held == held[:, :1, :])
    # ... and each sample period has a new value on every channel.
    assert np.all(held[1:, 0, :] != held[:-1, 0, :])
    assert np.all(n[0] != held[0, 0])


@pytest.mark.parametrize(
    "x",
    [
        np.random.default_rng(5).normal(size=7) * 10.0 ** np.arange(-150, 200, 50),
        np.array([1e-310, -1e-310, 5e-324, np.pi, -np.e, 1e308, -7.0]),  # subnormals, extremes
    ],
)
def test_zero_amplitude_passes_the_signal_bit_for_bit(x):
    noise = RandomNoise(size=len(x), channels=list(range(len(x))), amplitudes=[0.0] * len(x))
    context = noise.CreateDefaultContext()
    seed_context(noise, context, 9)
    noise.GetInputPort("signal").FixValue(context, x)
    y = noise.GetOutputPort("noisy_signal").Eval(context)
    assert np.array_equal(y, x) and y.tobytes() == x.tobytes()
    assert noise.GetOutputPort("noise").Eval(context).tobytes() == np.zeros(len(x)).tobytes()
    # Over time too (every held sample), and through make_torque_noise.
    _, n, y = simulate_noise(noise, x, seed=10, n_samples=50)
    assert y.tobytes() == np.tile(x, (50, 1)).tobytes() and not np.any(n)
    _, _, y = simulate_noise(
        make_torque_noise(make_satellite_plant(), delta_u=0.0, sample_period=1e-3),
        x[:3],
        seed=4,
        n_samples=50,
    )
    assert y.tobytes() == np.tile(x[:3], (50, 1)).tobytes()


def test_negative_zero_becomes_positive_zero():
    # Documented: the only value that does not pass bit for bit is -0.0 (-0.0 + 0.0 = +0.0).
    noise = RandomNoise(size=2, channels=[0, 1], amplitudes=[0.0, 0.0])
    context = noise.CreateDefaultContext()
    noise.GetInputPort("signal").FixValue(context, np.array([-0.0, 0.0]))
    y = noise.GetOutputPort("noisy_signal").Eval(context)
    assert np.array_equal(y, [0.0, 0.0]) and not np.any(np.signbit(y))


def test_zero_amplitude_does_not_change_the_other_streams():
    # Always len(channels) random channels: setting one amplitude to 0 leaves the others' noise
    # bit-identical (same seed).
    full = RandomNoise(size=3, channels=[0, 1, 2], amplitudes=[1.0, 1.0, 1.0])
    one_off = RandomNoise(size=3, channels=[0, 1, 2], amplitudes=[1.0, 0.0, 1.0])
    _, n_full, _ = simulate_noise(full, np.zeros(3), seed=21, n_samples=200)
    _, n_off, _ = simulate_noise(one_off, np.zeros(3), seed=21, n_samples=200)
    assert n_full[:, [0, 2]].tobytes() == n_off[:, [0, 2]].tobytes()
    assert not np.any(n_off[:, 1]) and np.all(n_full[:, 1] != 0)


def closed_loop_like_diagram(*, delta_q=1e-2, delta_v=1e-3, delta_u=1e-2):
    """The plant from add_satellite with the measurement and torque noise wired as in the
    runner (torque command held at zero), initial joint angles set as plant defaults."""
    builder = DiagramBuilder()
    plant, _ = add_satellite(builder)
    set_default_joint_positions(plant, INITIAL_JOINT_POSITIONS)
    measurement = builder.AddSystem(
        make_measurement_noise(plant, delta_q=delta_q, delta_v=delta_v, sample_period=1e-3)
    )
    torque = builder.AddSystem(make_torque_noise(plant, delta_u=delta_u, sample_period=1e-3))
    command = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(plant.get_state_output_port(), measurement.GetInputPort("signal"))
    builder.Connect(command.get_output_port(), torque.GetInputPort("signal"))
    builder.Connect(torque.GetOutputPort("noisy_signal"), plant.get_actuation_input_port())
    logs = {
        "measurement": LogVectorOutput(measurement.GetOutputPort("noise"), builder, 1e-3),
        "torque": LogVectorOutput(torque.GetOutputPort("noise"), builder, 1e-3),
    }
    return builder.Build(), plant, logs


def expected_initial_state(plant):
    q = np.zeros(plant.num_positions())
    q[0] = 1.0  # identity quaternion (w, x, y, z), base at the origin
    for name, position in INITIAL_JOINT_POSITIONS.items():
        q[plant.GetJointByName(name).position_start()] = position
    return np.concatenate([q, np.zeros(plant.num_velocities())])  # at rest


def run_seeded(seed, duration=0.05):
    diagram, plant, logs = closed_loop_like_diagram()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    seed_context(diagram, context, seed)
    x0 = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(context)).copy()
    simulator.AdvanceTo(duration)
    return x0, {key: log.FindLog(context).data().T.copy() for key, log in logs.items()}


def test_same_seed_same_noise_other_seed_other_noise():
    _, a = run_seeded(1004)
    _, b = run_seeded(1004)  # a new diagram in the same process: new RandomSource instances,
    _, c = run_seeded(1005)  # but the seed alone fixes their streams
    joints = joint_state_indices(make_satellite_plant())
    noisy = {"measurement": joints, "torque": [0, 1, 2]}
    for key, columns in noisy.items():
        assert a[key].shape == (51, 19 if key == "measurement" else 3)
        assert a[key].tobytes() == b[key].tobytes()
        assert np.all(a[key][:, columns] != c[key][:, columns])
    # The measurement and torque noise of one diagram are different streams (both 1e-2 here).
    assert np.all(a["measurement"][:, joints[:3]] != a["torque"])


def test_seeding_keeps_the_initial_state():
    diagram, plant, _ = closed_loop_like_diagram()
    expected = expected_initial_state(plant)
    for seed in (0, 1004, MAX_SEED):
        context = diagram.CreateDefaultContext()
        seed_context(diagram, context, seed)
        x = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(context))
        assert np.array_equal(x, expected)
    x0, _ = run_seeded(1004)
    assert np.array_equal(x0, expected)


def test_seeding_resets_a_state_set_in_the_context_before_it():
    # The pitfall seed_context documents: a state written into the context *before* seeding is
    # lost (reset to the plant defaults); written after, it stays.
    diagram, plant, _ = closed_loop_like_diagram()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    v = np.full(plant.num_velocities(), 0.1)
    plant.SetVelocities(plant_context, v)
    seed_context(diagram, context, 1)
    assert not np.any(plant.GetVelocities(plant_context))
    plant.SetVelocities(plant_context, v)
    assert np.array_equal(plant.GetVelocities(plant_context), v)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(size=0, channels=[0], amplitudes=[1.0]), "size = 0"),
        (dict(size=3, channels=[], amplitudes=[]), "channels = []"),
        (dict(size=3, channels=[3], amplitudes=[1.0]), "channel 3"),
        (dict(size=3, channels=[-1], amplitudes=[1.0]), "channel -1"),
        (dict(size=3, channels=[1, 1], amplitudes=[1.0, 1.0]), "repeated"),
        (dict(size=3, channels=[0, 1], amplitudes=[1.0]), "1 amplitudes [1.0] for 2 channels"),
        (dict(size=3, channels=[0], amplitudes=[-0.5]), "amplitude -0.5"),
        (dict(size=3, channels=[0], amplitudes=[math.nan]), "amplitude nan"),
        (dict(size=3, channels=[0], amplitudes=[math.inf]), "amplitude inf"),
        (dict(size=3, channels=[0], amplitudes=[1.0], sample_period=0.0), "sample_period = 0.0"),
        (dict(size=3, channels=[0], amplitudes=[1.0], sample_period=-1e-3), "-0.001"),
    ],
)
def test_uniform_noise_rejects_bad_arguments(kwargs, message):
    with pytest.raises(ValueError) as info:
        RandomNoise(**kwargs)
    assert message in str(info.value)


def test_make_noise_rejects_negative_amplitudes():
    plant = make_satellite_plant()
    with pytest.raises(ValueError, match="amplitude -0.001"):
        make_measurement_noise(plant, delta_q=1e-2, delta_v=-1e-3, sample_period=1e-3)
    with pytest.raises(ValueError, match="amplitude -1"):
        make_torque_noise(plant, delta_u=-1, sample_period=1e-3)


@pytest.mark.parametrize("seed", [-1, MAX_SEED + 1, 1.5, True, "3"])
def test_seed_context_rejects_bad_seeds(seed):
    noise = RandomNoise(size=1, channels=[0], amplitudes=[1.0])
    with pytest.raises(ValueError, match="seed = "):
        seed_context(noise, noise.CreateDefaultContext(), seed)
