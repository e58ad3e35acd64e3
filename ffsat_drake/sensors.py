"""Joint encoders, a measurement model the paper names but does not simulate (its abstract: joint
positions from encoders are not error-free, and rates from numerical differentiation are worse).

:class:`JointEncoders` replaces the paper's additive noise on the joint angles by Drake's
``RotaryEncoders`` (whole ticks, and its calibration offset as the bias), and the joint rates
either by the true rates plus the paper's uniform noise δ1 (``velocity="measured"``) or by Drake's
``DiscreteDerivative`` of the quantised angles at the control period (``"differentiated"``).
It has the ports of ``noise.UniformNoise`` (``signal`` -> ``noisy_signal``, ``noise``), so it takes
the measurement noise's place, and ``noise`` stays "measured minus true".
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, DiscreteDerivative, MatrixGain, PassThrough
from pydrake.systems.sensors import RotaryEncoders

from ffsat_drake.noise import UniformNoise
from ffsat_drake.plant import joint_position_indices, joint_velocity_indices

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
    the two previous ticks' readings). The base state passes unchanged. ``noise`` =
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
        offset: float = 0.0,
        velocity: str = "measured",
        delta_v: float = 0.0,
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
        else:
            noisy = builder.AddNamedSystem(
                "rate_noise",
                UniformNoise(size=nx, channels=v_r, amplitudes=[delta_v] * n, sample_period=period),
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
