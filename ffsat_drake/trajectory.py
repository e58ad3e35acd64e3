"""The desired end-effector path of section 7, and the reach check done before simulating."""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Multiplexer, Sine

from ffsat_drake.plant import JOINT_NAMES, end_effector_frame


class CircleTrajectorySource(Diagram):
    """The circle y_d(t) = c + r (cos ωt, sin ωt, 0) with its first and second derivatives,
    analytically (section 7: r = 0.5 m, ω = 0.03π rad/s, c = (2.3, 0.1, 0) m).

    .. pydrake_system::

        name: CircleTrajectorySource
        output_ports:
        - desired_trajectory

    ``desired_trajectory`` is (y_d, ẏ_d, ÿ_d), 9 values in world [m, m/s, m/s²].

    Built from Drake's C++ primitives (Sine, whose three outputs are the wave and its two
    derivatives, plus the constant center), so that no Python runs when the controller reads
    it at every tick: each component is A sin(ωt + φ), with (A, φ) = (r, π/2), (r, 0), (0, 0).
    """

    def __init__(self, *, radius: float, omega: float, center):
        super().__init__()
        self._omega = float(omega)
        self._center = np.asarray(center, dtype=float).reshape(3)
        self._amplitudes = np.array([radius, radius, 0.0], dtype=float)
        self._phases = np.array([math.pi / 2, 0.0, 0.0])
        builder = DiagramBuilder()
        sine = builder.AddNamedSystem(
            "sine", Sine(self._amplitudes, np.full(3, self._omega), self._phases)
        )
        stack = builder.AddNamedSystem("stack", Multiplexer([3, 3, 3]))
        center_9 = np.concatenate([self._center, np.zeros(6)])
        center = builder.AddNamedSystem("center", ConstantVectorSource(center_9))
        adder = builder.AddNamedSystem("add_center", Adder(2, 9))
        for i in range(3):  # y0, y1, y2: the wave, its first and second time derivatives
            builder.Connect(sine.get_output_port(i), stack.get_input_port(i))
        builder.Connect(stack.get_output_port(), adder.get_input_port(0))
        builder.Connect(center.get_output_port(), adder.get_input_port(1))
        builder.ExportOutput(adder.get_output_port(), "desired_trajectory")
        builder.BuildInto(self)

    @property
    def period(self) -> float:
        """The time of one lap, 2π/|ω| (infinite for ω = 0)."""
        return 2 * np.pi / abs(self._omega) if self._omega else np.inf

    def lap_positions(self, num_points: int) -> np.ndarray:
        """y_d at ``num_points`` times evenly over one lap, both ends included (num_points, 3)
        [m]; over 1 s for ω = 0 (a fixed point)."""
        lap = self.period if np.isfinite(self.period) else 1.0
        return self.evaluate(np.linspace(0.0, lap, num_points))[:, :3]

    def evaluate(self, t: float | np.ndarray) -> np.ndarray:
        """(y_d, ẏ_d, ÿ_d) at time(s) ``t``: shape (9,), or (len(t), 9) for an array; the
        output port's expressions in numpy (equal to it up to the last bit of a sine)."""
        A, w = self._amplitudes, self._omega
        angle = w * np.atleast_1d(np.asarray(t, dtype=float))[:, np.newaxis] + self._phases
        sin, cos = np.sin(angle), np.cos(angle)
        out = np.hstack([self._center + A * sin, A * w * cos, -A * (w * w) * sin])
        return out[0] if np.ndim(t) == 0 else out


class UnreachableTrajectoryError(ValueError):
    """The desired path leaves the arm's reach from its mount."""


def arm_reach(plant: MultibodyPlant, context: Context) -> tuple[np.ndarray, float]:
    """The arm's mount point p_WJ1 (joint 1's origin) and its reach: the summed distances
    joint1 → joint2 → joint3 → end effector, read from the model."""
    points = [
        plant.GetJointByName(name).frame_on_child().CalcPoseInWorld(context).translation()
        for name in JOINT_NAMES
    ]
    points.append(end_effector_frame(plant).CalcPoseInWorld(context).translation())
    reach = sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:], strict=True))
    return points[0], float(reach)


def check_reachable(
    plant: MultibodyPlant,
    context: Context,
    source: CircleTrajectorySource,
    *,
    margin: float,
    num_points: int = 360,
) -> None:
    """Raises UnreachableTrajectoryError unless every point of one lap of the path lies within
    ``reach - margin`` of the arm's mount at the pose in ``context`` (the initial one).

    Necessary, not sufficient: the base moves as the arm does, and a reachable point can still
    need a singular configuration; the controller's singularity guard covers the rest.
    """
    p_WJ1, reach = arm_reach(plant, context)
    y_d = source.lap_positions(num_points)
    distance = np.linalg.norm(y_d - p_WJ1, axis=1)
    worst = int(np.argmax(distance))
    if distance[worst] > reach - margin:
        raise UnreachableTrajectoryError(
            f"the desired path reaches {distance[worst]:.3f} m from the arm's mount at "
            f"{np.round(p_WJ1, 3).tolist()} (at y_d = {np.round(y_d[worst], 3).tolist()} m), "
            f"beyond its reach {reach:.3f} m minus the margin {margin:.3f} m"
        )
