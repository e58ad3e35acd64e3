"""The desired end-effector paths (section 7's circle, in any plane; a pose task's orientation),
stacked for the controller, and the reach check done before simulating."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import PrismaticJoint
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, ConstantVectorSource, Multiplexer, Sine

from ffsat_drake.plant import base_body_of
from ffsat_drake.tasks import DESIRED_SIZES, Task, desired_starts, rotation_vector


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

    def __init__(self, *, radius: float, omega: float, center, normal, delay: float = 0.0):
        """``delay`` [s]: the circle runs as y_d(t − delay) (its phases shifted by −ω delay)."""
        super().__init__()
        self._omega = float(omega)
        self._delay = float(delay)
        self._center = np.asarray(center, dtype=float).reshape(3)
        u, w = circle_basis(normal)
        self._amplitudes = float(radius) * np.hypot(u, w)
        self._phases = np.arctan2(u, w)
        builder = DiagramBuilder()
        phases = self._phases - self._omega * self._delay
        sine = builder.AddNamedSystem(
            "sine", Sine(self._amplitudes, np.full(3, self._omega), phases)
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
        return self.evaluate(self._delay + np.linspace(0.0, lap, num_points))[:, :3]

    def evaluate(self, t: float | np.ndarray) -> np.ndarray:
        """(y_d, ẏ_d, ÿ_d) at time(s) ``t``: shape (9,), or (len(t), 9) for an array; the
        output port's expressions in numpy (equal to it up to the last bit of a sine)."""
        A, w = self._amplitudes, self._omega
        times = np.atleast_1d(np.asarray(t, dtype=float))[:, np.newaxis] - self._delay
        angle = w * times + self._phases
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

    def __init__(self, *, R_WE0, rate: float, axis, delay: float = 0.0):
        """``delay`` [s]: the rotation runs as R_WEd(t − delay)."""
        super().__init__()
        self._R0 = np.asarray(R_WE0, dtype=float).reshape(3, 3)
        self._rate = float(rate)
        self._delay = float(delay)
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
                "sine",
                Sine(
                    self._amplitudes,
                    np.full(9, self._rate),
                    self._phases - self._rate * self._delay,
                ),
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
            angle = self._rate * (time - self._delay)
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

    @property
    def tasks(self) -> tuple[Task, ...]:
        return self._tasks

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


class ExcitedTrajectorySource(Diagram):
    """A :class:`DesiredTrajectorySource` built to run ``start`` late (its circles' and
    orientations' ``delay``), held at its value at ``start`` before it, plus a joint
    ``excitation`` (an ``excitation.JointExcitation``: Δq, Δq̇, Δq̈ at t) carried into the
    position tasks' reference through ``gain`` (m x n: the Generalized Jacobian J* at the
    initial pose, so that a tracked reference moves the joints by Δq to first order, ẏ = J* q̇):

        y_d(t) = y_s(max(t, start)) + J* Δq(t),  ẏ_d = ẏ_s + J* Δq̇,  ÿ_d = ÿ_s + J* Δq̈,

    with ẏ_s = ÿ_s = 0 (and an orientation's ω_d = α_d = 0) before ``start``. The excitation
    starts and ends at rest, so the reference is the source's outside its window.

    .. pydrake_system::

        name: ExcitedTrajectorySource
        output_ports:
        - desired_trajectory

    The source stays Drake's C++ primitives; a Python system after it holds and adds.
    """

    def __init__(self, *, source: DesiredTrajectorySource, start: float = 0.0,
                 excitation=None, gain=None):  # fmt: skip
        super().__init__()
        tasks = source.tasks
        if excitation is not None and any(task.kind != "position" for task in tasks):
            raise ValueError("excitation: only position tasks can take it (they all must be)")
        self._source, self._start = source, float(start)
        self._excitation = excitation
        self._gain = None if excitation is None else np.asarray(gain, dtype=float)
        size = sum(DESIRED_SIZES[task.kind] for task in tasks)
        rates = np.zeros(size, dtype=bool)  # the entries that are rates and accelerations
        for task, first in zip(tasks, desired_starts(tasks), strict=True):
            last = first + DESIRED_SIZES[task.kind]
            if task.kind != "orientation":
                rates[first + 3 : first + 9] = True
            if task.kind != "position":
                rates[last - 6 : last] = True
        self._held = source.evaluate(np.array([self._start]))[0]
        self._held[rates] = 0.0
        window = (excitation.start, excitation.start + excitation.duration) if excitation else ()
        self._window = window
        builder = DiagramBuilder()
        inner = builder.AddNamedSystem("source", source)
        gate = builder.AddNamedSystem("hold_and_excite", _HoldAndExcite(self, size))
        builder.Connect(inner.get_output_port(), gate.get_input_port())
        builder.ExportOutput(gate.get_output_port(), "desired_trajectory")
        builder.BuildInto(self)

    @property
    def circles(self) -> tuple[CircleTrajectorySource | None, ...]:
        return self._source.circles

    def _offset(self, t: float) -> np.ndarray | None:
        """J* (Δq, Δq̇, Δq̈) laid out as the position tasks' (y, ẏ, ÿ) blocks; None outside
        the excitation's window."""
        if not self._window or not self._window[0] < t < self._window[1]:
            return None
        m = self._gain.shape[0]
        dy = [self._gain @ d for d in self._excitation(t)]  # 3 x m
        return np.stack(dy).reshape(3, m // 3, 3).transpose(1, 0, 2).ravel()

    def at(self, t: float, source_value: np.ndarray) -> np.ndarray:
        """The output at time t from the source's output there."""
        out = self._held.copy() if t < self._start else source_value.copy()
        offset = self._offset(t)
        return out if offset is None else out + offset

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """The output at the times ``t``: (len(t), size)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        source = self._source.evaluate(t)
        return np.array([self.at(float(time), row) for time, row in zip(t, source, strict=True)])

    def outputs(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(y_d, ẏ_d) at the times ``t``, as :meth:`DesiredTrajectorySource.outputs`."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        y_d, yd_dot = self._source.outputs(np.maximum(t, self._start))
        yd_dot[t < self._start] = 0.0
        for k, time in enumerate(t):
            offset = self._offset(float(time))
            if offset is not None:
                y_d[k] += offset.reshape(-1, 3, 3)[:, 0].ravel()
                yd_dot[k] += offset.reshape(-1, 3, 3)[:, 1].ravel()
        return y_d, yd_dot


class _HoldAndExcite(LeafSystem):
    """:meth:`ExcitedTrajectorySource.at` on the delayed source's output."""

    def __init__(self, owner: ExcitedTrajectorySource, size: int):
        LeafSystem.__init__(self)
        source = self.DeclareVectorInputPort("source", size)
        self.DeclareVectorOutputPort(
            "desired_trajectory",
            size,
            lambda context, output: output.SetFromVector(
                owner.at(context.get_time(), source.Eval(context))
            ),
        )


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
    "ExcitedTrajectorySource",
    "CircleTrajectorySource",
    "OrientationTrajectorySource",
    "UnreachableTrajectoryError",
    "circle_basis",
    "arm_reach",
    "check_reachable",
]
