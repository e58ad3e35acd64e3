"""The desired end-effector paths (section 7's circle, in any plane; a pose task's orientation),
stacked for the controller, and the reach check done before simulating."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import PrismaticJoint
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Multiplexer, Sine

from ffsat_drake.plant import base_body_of
from ffsat_drake.tasks import Task, rotation_vector


def circle_basis(normal) -> tuple[np.ndarray, np.ndarray]:
    """(u, w): the circle's in-plane axes, with (u, w, n) right-handed and u the normalised
    projection of world X onto the plane (of world Y if the normal is along X). The normal
    (0, 0, 1) gives exactly u = X, w = Y: the paper's circle."""
    n = np.asarray(normal, dtype=float).reshape(3)
    n = n / np.linalg.norm(n)
    for axis in np.eye(3)[:2]:
        u = axis - (axis @ n) * n
        if np.linalg.norm(u) > 1e-6:
            break
    u = u / np.linalg.norm(u)
    return u, np.cross(n, u)


class CircleTrajectorySource(Diagram):
    """The circle y_d(t) = c + r (cos ωt u + sin ωt w) in the plane normal to ``normal``
    (:func:`circle_basis`), with its first and second derivatives, analytically (section 7:
    r = 0.5 m, ω = 0.03π rad/s, c = (2.3, 0.1, 0) m, normal Z).

    .. pydrake_system::

        name: CircleTrajectorySource
        output_ports:
        - desired_trajectory

    ``desired_trajectory`` is (y_d, ẏ_d, ÿ_d), 9 values in world [m, m/s, m/s²].

    Built from Drake's C++ primitives (Sine, whose three outputs are the wave and its two
    derivatives, plus the constant center), so that no Python runs when the controller reads
    it at every tick: each component is A_i sin(ωt + φ_i) with A_i = r |(u_i, w_i)| and
    φ_i = atan2(u_i, w_i) (normal Z: (A, φ) = (r, π/2), (r, 0), (0, 0)).
    """

    def __init__(self, *, radius: float, omega: float, center, normal):
        super().__init__()
        self._omega = float(omega)
        self._center = np.asarray(center, dtype=float).reshape(3)
        u, w = circle_basis(normal)
        self._amplitudes = float(radius) * np.hypot(u, w)
        self._phases = np.arctan2(u, w)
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


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class OrientationTrajectorySource(Diagram):
    """A pose task's desired orientation: R_WEd(t) = Rot(k, ρt) R_WE0, a constant rotation
    rate ρ about the world axis k from the initial orientation R_WE0 (ρ = 0: hold it).

    .. pydrake_system::

        name: OrientationTrajectorySource
        output_ports:
        - desired_orientation

    ``desired_orientation`` is (R_WEd row by row, ω_d = ρ k, α_d = 0): 15 values, world.

    By Rodrigues, R_WEd = R0 + sin(ρt) S R0 + (1 - cos(ρt)) S² R0 with S = [k]x: each entry is
    c + A sin(ρt + φ), built from Drake's Sine and a constant like the circle.
    """

    def __init__(self, *, R_WE0, rate: float, axis):
        super().__init__()
        self._R0 = np.asarray(R_WE0, dtype=float).reshape(3, 3)
        self._rate = float(rate)
        k = np.asarray(axis, dtype=float).reshape(3)
        self._axis = k / np.linalg.norm(k)
        S = _skew(self._axis)
        a, b = (S @ self._R0).ravel(), -(S @ S @ self._R0).ravel()  # a sin + b cos
        self._offset = np.concatenate(
            [(self._R0 + S @ S @ self._R0).ravel(), self._rate * self._axis, np.zeros(3)]
        )
        self._amplitudes, self._phases = np.hypot(a, b), np.arctan2(b, a)
        builder = DiagramBuilder()
        # Held (ρ = 0): R0 itself; the offset alone would be R0 + S²R0, its sine terms missing.
        held = np.concatenate([self._R0.ravel(), np.zeros(6)])
        constant = builder.AddNamedSystem(
            "constant", ConstantVectorSource(self._offset if self._rate else held)
        )
        if self._rate == 0.0:
            builder.ExportOutput(constant.get_output_port(), "desired_orientation")
        else:
            sine = builder.AddNamedSystem(
                "sine", Sine(self._amplitudes, np.full(9, self._rate), self._phases)
            )
            stack = builder.AddNamedSystem("stack", Multiplexer([9, 6]))
            zeros = builder.AddNamedSystem("zeros", ConstantVectorSource(np.zeros(6)))
            adder = builder.AddNamedSystem("add_offset", Adder(2, 15))
            builder.Connect(sine.get_output_port(0), stack.get_input_port(0))
            builder.Connect(zeros.get_output_port(), stack.get_input_port(1))
            builder.Connect(stack.get_output_port(), adder.get_input_port(0))
            builder.Connect(constant.get_output_port(), adder.get_input_port(1))
            builder.ExportOutput(adder.get_output_port(), "desired_orientation")
        builder.BuildInto(self)

    def evaluate(self, t: float | np.ndarray) -> np.ndarray:
        """The output at time(s) ``t``: (15,) or (len(t), 15), from the rotation itself."""
        times = np.atleast_1d(np.asarray(t, dtype=float))
        S = _skew(self._axis)
        out = np.empty((len(times), 15))
        for i, time in enumerate(times):
            angle = self._rate * time
            R = (np.eye(3) + math.sin(angle) * S + (1 - math.cos(angle)) * S @ S) @ self._R0
            out[i] = np.concatenate([R.ravel(), self._offset[9:]])
        return out[0] if np.ndim(t) == 0 else out


class DesiredTrajectorySource(Diagram):
    """Every task's desired trajectory, stacked in task order (``tasks.DESIRED_SIZES``): a
    position task's circle (9 values), a pose task's circle and orientation (24), an
    orientation task's orientation alone (15: its circle is None).

    .. pydrake_system::

        name: DesiredTrajectorySource
        output_ports:
        - desired_trajectory
    """

    def __init__(self, *, tasks: Sequence[Task],
                 circles: Sequence[CircleTrajectorySource | None],
                 orientations: Sequence[OrientationTrajectorySource | None]):  # fmt: skip
        super().__init__()
        self._tasks = tuple(tasks)
        self._circles = tuple(circles)
        self._orientations = tuple(orientations)
        builder = DiagramBuilder()
        sources = []
        for i, (circle, orientation) in enumerate(zip(circles, orientations, strict=True)):
            if circle is not None:
                sources.append(builder.AddNamedSystem(f"circle_{i}", circle).get_output_port())
            if orientation is not None:
                system = builder.AddNamedSystem(f"orientation_{i}", orientation)
                sources.append(system.get_output_port())
        stack = builder.AddNamedSystem("stack", Multiplexer([p.size() for p in sources]))
        for i, port in enumerate(sources):
            builder.Connect(port, stack.get_input_port(i))
        builder.ExportOutput(stack.get_output_port(), "desired_trajectory")
        builder.BuildInto(self)

    @property
    def circles(self) -> tuple[CircleTrajectorySource | None, ...]:
        return self._circles

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """The output at the times ``t``: (len(t), size)."""
        parts = []
        for circle, orientation in zip(self._circles, self._orientations, strict=True):
            if circle is not None:
                parts.append(circle.evaluate(np.atleast_1d(t)))
            if orientation is not None:
                parts.append(orientation.evaluate(np.atleast_1d(t)))
        return np.hstack(parts)

    def outputs(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(y_d, ẏ_d) at the times ``t``, each (len(t), m): a pose task's orientation rows are
        the rotation vector of R_WEd and ω_d."""
        y_d, yd_dot = [], []
        for circle, orientation in zip(self._circles, self._orientations, strict=True):
            if circle is not None:
                c = circle.evaluate(np.atleast_1d(t))
                y_d.append(c[:, :3])
                yd_dot.append(c[:, 3:6])
            if orientation is not None:
                o = orientation.evaluate(np.atleast_1d(t))
                y_d.append(np.array([rotation_vector(R.reshape(3, 3)) for R in o[:, :9]]))
                yd_dot.append(o[:, 9:12])
        return np.hstack(y_d), np.hstack(yd_dot)


class UnreachableTrajectoryError(ValueError):
    """The desired path leaves the arm's reach from its mount."""


def arm_reach(plant: MultibodyPlant, context: Context, frame_name: str) -> tuple[np.ndarray, float]:
    """The mount point (the origin of the first joint from the base towards ``frame_name``) and
    the arm's reach: the summed distances joint → joint → ... → the frame, read from the model at
    the pose in ``context`` (a prismatic joint adds its upper limit; infinite if it has none)."""
    frame = plant.GetFrameByName(frame_name)
    inboard = {}
    for i in plant.GetJointIndices():
        joint = plant.get_joint(i)
        inboard[joint.child_body().index()] = joint
    base = base_body_of(plant).index()
    chain, body = [], frame.body().index()
    while body != base and body in inboard:
        chain.append(inboard[body])
        body = inboard[body].parent_body().index()
    chain.reverse()
    if not chain:
        p = frame.CalcPoseInWorld(context).translation()
        return p, 0.0
    points = [joint.frame_on_child().CalcPoseInWorld(context).translation() for joint in chain]
    points.append(frame.CalcPoseInWorld(context).translation())
    reach = sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:], strict=True))
    for joint in chain:
        if isinstance(joint, PrismaticJoint):
            reach += float(np.max(np.abs(np.r_[joint.position_lower_limits(),
                                               joint.position_upper_limits()])))  # fmt: skip
    return points[0], float(reach)


def check_reachable(
    plant: MultibodyPlant,
    context: Context,
    source: CircleTrajectorySource,
    *,
    margin: float,
    frame_name: str,
    num_points: int = 360,
) -> None:
    """Raises UnreachableTrajectoryError unless every point of one lap of the path lies within
    ``reach - margin`` of the arm's mount (:func:`arm_reach` of ``frame_name``) at the pose in
    ``context`` (the initial one).

    Necessary, not sufficient: the base moves as the arm does, and a reachable point can still
    need a singular configuration; the controller's singularity guard covers the rest.
    """
    p_WJ1, reach = arm_reach(plant, context, frame_name)
    y_d = source.lap_positions(num_points)
    distance = np.linalg.norm(y_d - p_WJ1, axis=1)
    worst = int(np.argmax(distance))
    if distance[worst] > reach - margin:
        raise UnreachableTrajectoryError(
            f"the desired path of {frame_name!r} reaches {distance[worst]:.3f} m from its arm's "
            f"mount at {np.round(p_WJ1, 3).tolist()} (at y_d = "
            f"{np.round(y_d[worst], 3).tolist()} m), beyond its reach {reach:.3f} m minus the "
            f"margin {margin:.3f} m"
        )


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "DesiredTrajectorySource",
    "CircleTrajectorySource",
    "OrientationTrajectorySource",
    "UnreachableTrajectoryError",
    "circle_basis",
    "arm_reach",
    "check_reachable",
]
