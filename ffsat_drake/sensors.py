"""The measurement models the paper names but does not simulate (its abstract: joint positions
from encoders are not error-free, and rates from numerical differentiation are worse; its eq. 40
gives the controller the true base state).

:class:`JointEncoders` replaces the paper's additive noise on the joint angles by Drake's
``RotaryEncoders`` (whole ticks, and its calibration offset as the bias), and the joint rates
either by the true rates plus the paper's uniform noise δ1 (``velocity="measured"``) or by Drake's
``DiscreteDerivative`` of the quantised angles at the control period (``"differentiated"``),
optionally smoothed by a first-order discrete low-pass filter. It has the ports of
``noise.RandomNoise`` (``signal`` -> ``noisy_signal``, ``noise``), so it takes the measurement
noise's place, and ``noise`` stays "measured minus true".

:class:`BaseSensor` measures the base too: a star tracker's attitude error and a gyro's rate
error, in the base frame, on top of whatever the joint sensor did.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    DiscreteDerivative,
    LinearSystem,
    MatrixGain,
    PassThrough,
)
from pydrake.systems.sensors import RotaryEncoders

from ffsat_drake.estimators.lowpass import lowpass_alpha
from ffsat_drake.noise import RandomNoise
from ffsat_drake.plant import base_body_of, joint_position_indices, joint_velocity_indices

VELOCITY_SOURCES = ("measured", "differentiated")


class JointEncoders(Diagram):
    """Encoders on the driven joints of ``plant``'s state x = [q; v].

    .. pydrake_system::

        name: JointEncoders
        input_ports:
        - signal
        output_ports:
        - noisy_signal
        - noise

    ``noisy_signal`` is x with each joint angle q_r replaced by RotaryEncoders' reading
    floor((q_r - offset) / Δ) Δ, Δ = 2π / ``ticks_per_revolution`` (so q̃_r - q_r lies in
    (-Δ - offset, -offset]), and each joint rate by the true rate plus uniform noise on
    [-``delta_v``, ``delta_v``] drawn every ``period`` (``velocity="measured"``), or by the
    backward difference of the readings at ``period`` (``"differentiated"``: Drake's
    DiscreteDerivative, zero until it has two samples; read at a tick, it is the difference of
    the two previous ticks' readings), then, if ``velocity_cutoff`` ω_c > 0, through the
    first-order filter r_k = r_(k-1) + α (d_k - r_(k-1)), α = 1 - exp(-ω_c period)
    (``estimators.lowpass.lowpass_alpha``; a discrete ``LinearSystem``, read at the same tick
    as its input d_k: it adds no sample of delay). The base state passes unchanged. ``noise`` =
    ``noisy_signal`` - ``signal``. For a prismatic joint the "angle" is a length [m] and a tick
    is 2π / ticks_per_revolution metres.

    The calibration offset is a context parameter of the inner ``encoders``: the seeding resets
    parameters, so :meth:`set_offsets` writes it after ``noise.seed_context``.
    """

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        ticks_per_revolution: int,
        offset: float,
        velocity: str,
        velocity_cutoff: float,
        delta_v: float,
        period: float,
    ):
        Diagram.__init__(self)
        if velocity not in VELOCITY_SOURCES:
            raise ValueError(f"velocity = {velocity!r}; expected one of {VELOCITY_SOURCES}")
        if int(ticks_per_revolution) != ticks_per_revolution or ticks_per_revolution < 1:
            raise ValueError(
                f"ticks_per_revolution = {ticks_per_revolution!r}; expected an integer >= 1"
            )
        nx, nq = plant.num_multibody_states(), plant.num_positions()
        q_r = [int(i) for i in joint_position_indices(plant)]
        v_r = [nq + int(i) for i in joint_velocity_indices(plant)]
        n = len(q_r)
        self._offset = float(offset)
        builder = DiagramBuilder()
        x = builder.AddNamedSystem("signal", PassThrough(nx)).get_output_port()
        builder.ExportInput(builder.GetSubsystemByName("signal").get_input_port(), "signal")
        self._encoders = builder.AddNamedSystem(
            "encoders", RotaryEncoders(nx, q_r, [int(ticks_per_revolution)] * n)
        )
        builder.Connect(x, self._encoders.get_input_port())
        if velocity == "differentiated":
            derivative = builder.AddNamedSystem(
                "derivative", DiscreteDerivative(n, period, suppress_initial_transient=True)
            )
            builder.Connect(self._encoders.get_output_port(), derivative.get_input_port())
            rates = derivative.get_output_port()
            if velocity_cutoff > 0:
                # State s = r_(k-1), output (1 - α) s + α d_k = r_k, update s <- r_k.
                alpha, eye = lowpass_alpha(velocity_cutoff, period), np.eye(n)
                smooth = builder.AddNamedSystem(
                    "velocity_filter",
                    LinearSystem(
                        (1 - alpha) * eye, alpha * eye, (1 - alpha) * eye, alpha * eye, period
                    ),
                )
                builder.Connect(rates, smooth.get_input_port())
                rates = smooth.get_output_port()
        else:
            noisy = builder.AddNamedSystem(
                "rate_noise",
                RandomNoise(size=nx, channels=v_r, amplitudes=[delta_v] * n, sample_period=period),
            )
            builder.Connect(x, noisy.GetInputPort("signal"))
            select = np.zeros((n, nx))
            select[range(n), v_r] = 1.0
            rate_gain = builder.AddSystem(MatrixGain(select))
            builder.Connect(noisy.GetOutputPort("noisy_signal"), rate_gain.get_input_port())
            rates = rate_gain.get_output_port()
        keep = np.eye(nx)
        keep[q_r + v_r, q_r + v_r] = 0.0  # the base state, as it is
        place_q, place_v = np.zeros((nx, n)), np.zeros((nx, n))
        place_q[q_r, range(n)] = 1.0
        place_v[v_r, range(n)] = 1.0
        measured = builder.AddNamedSystem("measured", Adder(3, nx))
        for i, (port, gain) in enumerate(
            ((x, keep), (self._encoders.get_output_port(), place_q), (rates, place_v))
        ):
            system = builder.AddSystem(MatrixGain(gain))
            builder.Connect(port, system.get_input_port())
            builder.Connect(system.get_output_port(), measured.get_input_port(i))
        minus = builder.AddSystem(MatrixGain(-np.eye(nx)))
        builder.Connect(x, minus.get_input_port())
        noise = builder.AddNamedSystem("noise", Adder(2, nx))
        builder.Connect(measured.get_output_port(), noise.get_input_port(0))
        builder.Connect(minus.get_output_port(), noise.get_input_port(1))
        builder.ExportOutput(measured.get_output_port(), "noisy_signal")
        builder.ExportOutput(noise.get_output_port(), "noise")
        builder.BuildInto(self)
        self.set_name("measurement_noise")

    def set_offsets(self, root_context: Context) -> None:
        """Writes the calibration offset into the encoders' parameters (after seeding)."""
        context = self._encoders.GetMyMutableContextFromRoot(root_context)
        size = self._encoders.get_output_port().size()
        self._encoders.set_calibration_offsets(context, np.full(size, self._offset))


def _quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a ⊗ b for quaternions (w, x, y, z) (Hamilton: R(a ⊗ b) = R(a) R(b))."""
    w1, v1, w2, v2 = a[0], a[1:], b[0], b[1:]
    return np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])


def rotation_quaternion(rotation_vector: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of the rotation by |θ| about θ/|θ|."""
    angle = float(np.linalg.norm(rotation_vector))
    if angle == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) / angle * rotation_vector])


class _BaseMeasurement(LeafSystem):
    """x with the base attitude and angular velocity as a star tracker and a gyro measure them,
    given their errors n = [δθ_B; δω_B]; direct feedthrough."""

    def __init__(self, plant: MultibodyPlant):
        super().__init__()
        base = base_body_of(plant)
        nx = plant.num_multibody_states()
        self._quaternion = base.floating_positions_start() + np.arange(4)
        self._rate = plant.num_positions() + base.floating_velocities_start_in_v() + np.arange(3)
        self._state_input = self.DeclareVectorInputPort("signal", nx)
        self._noise_input = self.DeclareVectorInputPort("noise", 6)
        self.DeclareVectorOutputPort("noisy_signal", nx, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        x = self._state_input.Eval(context).copy()
        n = self._noise_input.Eval(context)
        q_WB = x[self._quaternion] / np.linalg.norm(x[self._quaternion])
        q_WB_measured = _quaternion_product(q_WB, rotation_quaternion(n[:3]))
        # The gyro measures w_B = R_WBᵀ w_W plus its error; it is expressed in world by the
        # measured attitude, as the navigation would.
        R_WB = RotationMatrix(Quaternion(q_WB)).matrix()
        R_WB_measured = RotationMatrix(Quaternion(q_WB_measured)).matrix()
        x[self._rate] = R_WB_measured @ (R_WB.T @ x[self._rate] + n[3:])
        x[self._quaternion] = q_WB_measured
        output.SetFromVector(x)


class BaseSensor(Diagram):
    """A star tracker and a gyro on the base of ``plant``'s state x = [q; v].

    .. pydrake_system::

        name: BaseSensor
        input_ports:
        - signal
        output_ports:
        - noisy_signal
        - noise

    ``noise`` is n = [δθ_B; δω_B] (6): the attitude error as a rotation vector in the base frame
    B [rad] and the angular-rate error in B [rad/s], each component independent, uniform on
    [-a, a] or Gaussian with σ = a (``distribution``; a = ``attitude`` or ``rate``), drawn every
    ``sample_period`` and held (``noise.RandomNoise``). ``noisy_signal`` is x with the base
    attitude R̃_WB = R_WB exp([δθ_B]×) (its quaternion q ⊗ q(δθ_B)) and the base angular
    velocity R̃_WB (R_WBᵀ ω_W + δω_B); every other entry (the base position and translational
    velocity, the joints) passes unchanged: the paper's controller reads them as they come.
    """

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        attitude: float,
        rate: float,
        distribution: str,
        sample_period: float,
    ):
        Diagram.__init__(self)
        builder = DiagramBuilder()
        errors = builder.AddNamedSystem(
            "random_errors",
            RandomNoise(
                size=6,
                channels=range(6),
                amplitudes=[attitude] * 3 + [rate] * 3,
                sample_period=sample_period,
                distribution=distribution,
                name="random_errors",
            ),
        )
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
        builder.Connect(zero.get_output_port(), errors.GetInputPort("signal"))
        measurement = builder.AddNamedSystem("measurement", _BaseMeasurement(plant))
        builder.Connect(errors.GetOutputPort("noise"), measurement.GetInputPort("noise"))
        builder.ExportInput(measurement.GetInputPort("signal"), "signal")
        builder.ExportOutput(measurement.GetOutputPort("noisy_signal"), "noisy_signal")
        builder.ExportOutput(errors.GetOutputPort("noise"), "noise")
        builder.BuildInto(self)
        self.set_name("base_sensor")


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "JointEncoders",
    "BaseSensor",
    "VELOCITY_SOURCES",
]
