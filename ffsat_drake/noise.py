"""Additive random noise on signals: the paper's homogeneous (uniform) measurement and actuation
disturbances of section 6 (eq. 40, Table 1), a Gaussian alternative, and the seeding that makes
every run reproducible.

The noise is Drake's ``RandomSource`` (uniform on [0, 1) or standard normal, drawn every
``sample_period`` and held in between) mapped affinely to [-a, a] (uniform) or scaled by σ
(Gaussian) and added to the signal. Random values come from the context: seed every run with
:func:`seed_context`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, AffineSystem, RandomSource

from ffsat_drake.plant import joint_state_indices
from ffsat_drake.util import is_finite

#: The distributions of :class:`RandomNoise`: "uniform" (the paper's; an amplitude is the
#: half-width a) and "gaussian" (an amplitude is the standard deviation σ).
DISTRIBUTIONS = ("uniform", "gaussian")

DEFAULT_SAMPLE_PERIOD = 1e-3
"""Noise sample period [s]: a new draw every control tick (the README's defaults)."""

MAX_SEED = 2**32 - 1
"""Largest seed :func:`seed_context` accepts; Drake's generator (mt19937) reduces a seed modulo
2**32, so larger seeds would silently repeat smaller ones."""


def _checked_arguments(
    size: int,
    channels: Sequence[int],
    amplitudes: Sequence[float],
    sample_period: float,
    distribution: str,
) -> tuple[int, list[int], list[float]]:
    """:class:`RandomNoise`'s arguments checked (ValueError naming the one out of range), as
    (size, channels, amplitudes) of plain ints and a list."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise ValueError(f"RandomNoise: size = {size!r}; must be an integer >= 1")
    size = int(size)
    channels = list(channels)
    amplitudes = list(amplitudes)
    if not channels:
        raise ValueError("RandomNoise: channels = []; give at least one channel")
    for c in channels:
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or not 0 <= c < size:
            raise ValueError(
                f"RandomNoise: channel {c!r} in channels = {channels}; each channel must be "
                f"an integer index in [0, {size})"
            )
    channels = [int(c) for c in channels]
    if len(set(channels)) != len(channels):
        raise ValueError(f"RandomNoise: channels = {channels} has repeated entries")
    if len(amplitudes) != len(channels):
        raise ValueError(
            f"RandomNoise: {len(amplitudes)} amplitudes {amplitudes} for {len(channels)} "
            f"channels {channels}; give one amplitude per channel"
        )
    for a in amplitudes:
        if not is_finite(a) or a < 0:
            raise ValueError(
                f"RandomNoise: amplitude {a!r} in amplitudes = {amplitudes}; each amplitude "
                "must be a finite number >= 0"
            )
    if not is_finite(sample_period) or sample_period <= 0:
        raise ValueError(
            f"RandomNoise: sample_period = {sample_period!r}; must be a finite number > 0 [s]"
        )
    if distribution not in DISTRIBUTIONS:
        raise ValueError(
            f"RandomNoise: distribution = {distribution!r}; expected one of {DISTRIBUTIONS}"
        )
    return size, channels, amplitudes


class RandomNoise(Diagram):
    """Adds independent uniform noise on [-a_j, a_j] (``distribution="uniform"``, the paper's) or
    Gaussian noise N(0, a_j²) (``"gaussian"``: a_j is σ) to the selected channels of a vector
    signal. What follows is said of the uniform case; the Gaussian one differs only in the
    source (kGaussian) and the map n[channels[j]] = a_j w_j.

    .. pydrake_system::

        name: RandomNoise
        input_ports:
        - signal
        output_ports:
        - noisy_signal
        - noise

    ``noise`` = n, ``noisy_signal`` = signal + n, both of length ``size``, with
    n[channels[j]] = a_j (2 w_j - 1) for the j-th output w_j ~ U[0, 1) of an inner
    ``RandomSource`` (a new draw every ``sample_period`` seconds, held in between: a
    zero-order-hold, band-limited white noise) and n[i] = +0.0 exactly for every index i not in
    ``channels``. Although w_j < 1, the rounded product 2 a_j w_j can equal 2 a_j, so a sample
    can reach +a_j: all samples lie in the closed interval [-a_j, a_j]. Mean 0, variance
    a_j^2 / 3, channels independent.

    Inside (named): ``random_source`` (RandomSource, kUniform, ``len(channels)`` outputs),
    ``noise_map`` (a stateless AffineSystem n = D w + y0 with D[channels[j], j] = 2 a_j,
    y0[channels[j]] = -a_j, zeros elsewhere) and ``adder`` (Adder, signal + n).

    All ``len(channels)`` random channels are drawn even when some amplitudes are zero, so
    changing one amplitude never changes the random stream of the others (nor of any other random
    system in the same diagram).

    A zero amplitude passes the signal through exactly: n = +0.0 and x + 0.0 == x bit for bit for
    every x except x = -0.0, which becomes +0.0 (IEEE 754: -0.0 + 0.0 = +0.0; the two compare
    equal).

    Timing: the source updates at t = 0, h, 2h, ... (h = ``sample_period``); a publish event (a
    logger) at t = k h sees the value held on [(k-1) h, k h), i.e. every such sample is a fresh
    draw, and the value at t = 0 is the one set by :func:`seed_context`.

    Random values come from the context (the ``RandomSource`` seed is a context parameter): an
    unseeded default context uses a per-instance seed that depends only on how many
    RandomSources the process built before, not on the run; call :func:`seed_context` for each
    run.
    """

    def __init__(
        self,
        *,
        size: int,
        channels: Sequence[int],
        amplitudes: Sequence[float],
        sample_period: float = DEFAULT_SAMPLE_PERIOD,
        distribution: str = "uniform",
        name: str = "uniform_noise",
    ):
        """Constructs the noise system.

        Args:
            size: length of the input and output signals (>= 1).
            channels: distinct indices into the signal (0 <= channel < size) that receive noise;
                at least one.
            amplitudes: one half-width a_j >= 0 (finite) per channel, in the signal's units.
            sample_period: time between draws [s] (> 0, finite).
            distribution: one of :data:`DISTRIBUTIONS`.
            name: the system's name in a diagram.

        Raises:
            ValueError: an argument is out of range (the message names it and its value).
        """
        Diagram.__init__(self)
        size, channels, amplitudes = _checked_arguments(
            size, channels, amplitudes, sample_period, distribution
        )
        self._size = size
        self._channels = tuple(channels)
        self._amplitudes = tuple(float(a) for a in amplitudes)
        self._sample_period = float(sample_period)

        m = len(channels)
        D = np.zeros((size, m))
        y0 = np.zeros(size)
        uniform = distribution == "uniform"
        for j, (c, a) in enumerate(zip(self._channels, self._amplitudes, strict=True)):
            D[c, j] = 2.0 * a if uniform else a
            if uniform:
                y0[c] = -a if a > 0 else 0.0  # +0.0, never -0.0: a zero-amplitude n is +0.0.
        kind = RandomDistribution.kUniform if uniform else RandomDistribution.kGaussian

        builder = DiagramBuilder()
        source = builder.AddNamedSystem("random_source", RandomSource(kind, m, self._sample_period))
        noise_map = builder.AddNamedSystem(
            "noise_map",
            AffineSystem(
                A=np.zeros((0, 0)),
                B=np.zeros((0, m)),
                f0=np.zeros(0),
                C=np.zeros((size, 0)),
                D=D,
                y0=y0,
            ),
        )
        adder = builder.AddNamedSystem("adder", Adder(2, size))
        builder.Connect(source.get_output_port(0), noise_map.get_input_port(0))
        builder.Connect(noise_map.get_output_port(0), adder.get_input_port(1))
        builder.ExportInput(adder.get_input_port(0), "signal")
        builder.ExportOutput(adder.get_output_port(0), "noisy_signal")
        builder.ExportOutput(noise_map.get_output_port(0), "noise")
        builder.BuildInto(self)
        self.set_name(name)

        self._random_source = source
        self._signal_input = self.GetInputPort("signal")
        self._noisy_signal_output = self.GetOutputPort("noisy_signal")
        self._noise_output = self.GetOutputPort("noise")

    @property
    def size(self) -> int:
        """Length of the signal."""
        return self._size

    @property
    def channels(self) -> tuple[int, ...]:
        """Indices of the noisy channels."""
        return self._channels

    @property
    def amplitudes(self) -> tuple[float, ...]:
        """Half-widths a_j, one per channel."""
        return self._amplitudes

    @property
    def sample_period(self) -> float:
        """Time between draws [s]."""
        return self._sample_period

    def random_source(self) -> RandomSource:
        """The inner ``RandomSource``."""
        return self._random_source

    def get_signal_input_port(self):
        return self._signal_input

    def get_noisy_signal_output_port(self):
        return self._noisy_signal_output

    def get_noise_output_port(self):
        return self._noise_output


def make_measurement_noise(
    plant: MultibodyPlant,
    *,
    delta_q: float,
    delta_v: float,
    sample_period: float,
    distribution: str = "uniform",
) -> RandomNoise:
    """Measurement noise on the plant state x = [q; v] (section 6): uniform on
    [-delta_q, delta_q] [rad] on each joint position q_r and on [-delta_v, delta_v] [rad/s] on
    each joint velocity q̇_r (or, ``distribution="gaussian"``, Gaussian with σ = delta_q and
    delta_v); the base state (quaternion, position, spatial velocity) untouched, so the output
    is x̄ = [q_b, q̄_r; v_b, q̄̇_r].

    Size ``plant.num_multibody_states()``; channels ``joint_state_indices(plant)`` (every driven
    joint's position, then every joint's rate: n each), amplitudes (delta_q x n, delta_v x n).
    Named "measurement_noise".
    Connect ``plant.get_state_output_port()`` to its ``signal`` input.
    """
    channels = joint_state_indices(plant)
    n_q = len(channels) // 2
    return RandomNoise(
        size=plant.num_multibody_states(),
        channels=[int(c) for c in channels],
        amplitudes=[delta_q] * n_q + [delta_v] * (len(channels) - n_q),
        sample_period=sample_period,
        distribution=distribution,
        name="measurement_noise",
    )


def make_torque_noise(
    plant: MultibodyPlant, *, delta_u: float, sample_period: float
) -> RandomNoise:
    """Actuation noise ū = u + δu (section 6): uniform on [-delta_u, delta_u] [N m] on each of
    the ``plant.num_actuators()`` joint torques. Named "torque_noise". Connect the controller's
    torque to its ``signal`` input and its ``noisy_signal`` output to
    ``plant.get_actuation_input_port()``."""
    n_u = plant.num_actuators()
    return RandomNoise(
        size=n_u,
        channels=list(range(n_u)),
        amplitudes=[delta_u] * n_u,
        sample_period=sample_period,
        name="torque_noise",
    )


def seed_context(diagram: Diagram, context: Context, seed: int) -> None:
    """Seeds every random system of ``diagram`` for one run:
    ``diagram.SetRandomContext(context, RandomGenerator(seed))``.

    Each ``RandomSource`` draws its own seed from the generator in the diagram's (deterministic)
    system order, so a seed fixes all noise streams: the same seed gives bit-identical noise, and
    the measurement and torque noise of one diagram are independent. Adding or removing a random
    system changes the streams of the others; keep the diagram structure fixed (a zero amplitude
    rather than no noise system) to compare scenarios with common random numbers.

    Warning:
        This call resets *every* state of the context to its default or random value, including
        the plant's state. Initial conditions survive it only if they are either

        - set as plant defaults before it (``plant.GetJointByName("joint1").set_default_angle(q)``
          or ``plant.SetDefaultPositions(q)``; the free base defaults to identity orientation at
          the origin, at rest), or
        - written into the context after it (``plant.SetPositions(plant_context, q)``).

    Args:
        diagram: the root diagram that owns ``context``.
        context: its root context.
        seed: an integer in [0, 2**32 - 1].

    Raises:
        ValueError: ``seed`` is not an integer in range.
    """
    if (
        isinstance(seed, bool)
        or not isinstance(seed, (int, np.integer))
        or not (0 <= seed <= MAX_SEED)
    ):
        raise ValueError(f"seed = {seed!r}; must be an integer in [0, {MAX_SEED}]")
    diagram.SetRandomContext(context, RandomGenerator(int(seed)))


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "RandomNoise",
    "make_measurement_noise",
    "make_torque_noise",
    "seed_context",
    "MAX_SEED",
    "DISTRIBUTIONS",
]
