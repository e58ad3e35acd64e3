"""From the base wrench a controller asks of the thrusters to their forces: the allocation to
non-negative bounded forces (``actuators.allocate_thrust``) at the control ticks, and the
wheels' momentum management (unloading).

Momentum management, the classic desaturation (:class:`WheelUnloading`): when a wheel's speed
passes the fraction ``above`` of its speed limit, the thrusters torque the base against the
wheels' momentum h_w, τ = -``rate`` h_w (world), until every wheel is below half of that
fraction. The wheels, which hold the base's attitude, take the torque up and spin down: the
momentum leaves the system through the thrusters. The torque is scaled into what the
thrusters can make as a pure torque (:func:`pure_torque_limits`), so that unloading never
pushes the base.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import BasicVector, LeafSystem
from scipy.optimize import linprog

from ffsat_drake.actuators import (
    allocation_forces,
    damped_thrust_matrix,
    thrust_matrix,
)
from ffsat_drake.util import check_number


def pure_torque_limits(A: np.ndarray, max_force: float) -> np.ndarray:
    """τ_max (3): the largest pure torque about each base axis (no force, no other torque)
    the thrusters of ``A`` (``actuators.thrust_matrix``) make with forces in [0, ``max_force``]
    (a linear program each; the smaller of the two signs). A torque τ with Σ|τ_j|/τ_max,j <= 1
    is then within reach (a convex combination of the six pure torques ±τ_max,j e_j)."""
    n = A.shape[1]
    limits = np.zeros(3)
    for j in range(3):
        reach = []
        for sign in (1.0, -1.0):  # maximise t subject to A f = t sign e_j, 0 <= f <= max_force
            target = np.zeros((6, 1))
            target[j] = -sign
            solved = linprog(
                c=np.r_[np.zeros(n), -1.0],
                A_eq=np.hstack([A, target]),
                b_eq=np.zeros(6),
                bounds=[(0.0, max_force)] * n + [(0.0, None)],
            )
            reach.append(solved.x[-1] if solved.status == 0 else 0.0)
        limits[j] = min(reach)
    return limits


@dataclass(frozen=True)
class WheelUnloading:
    """The wheels :class:`ThrustAllocation` unloads and its policy: unit ``axes`` (base frame,
    in ``wheel_state``'s order), axial ``inertia`` [kg m²], speed limit ``max_speed``
    [rad/s]; on above ``above`` x ``max_speed``, off below half of it, at the ``rate`` [1/s]."""

    axes: Sequence[Sequence[float]]
    inertia: float
    max_speed: float
    above: float
    rate: float


class ThrustAllocation(LeafSystem):
    """The thrusters' forces for the base wrench asked of them, held between control ticks.

    .. pydrake_system::

        name: ThrustAllocation
        input_ports:
        - wrench_command
        - body_poses
        - wheel_state
        output_ports:
        - thrust_command
        - base_wrench

    ``wrench_command`` (one entry per row of ``rows``) is the part of the base wrench
    [torque; force] (about the base's origin Bo, in world; the rows ``rows`` of it, the others
    zero) a controller commands; absent when ``rows`` is empty. ``body_poses`` is
    ``plant.get_body_poses_output_port()``. ``wheel_state`` (2w, as
    ``actuators.WheelLimits`` reads it) only with ``unloading``.
    ``thrust_command`` (n) is the forces [N] in [0, ``max_force``] whose wrench is closest to
    the wrench asked (``actuators.allocate_thrust``, the wrench turned into the base frame B),
    to connect to ``actuators.Thrusters``; ``base_wrench`` (6) the wrench asked, world, the
    unloading torque included.

    With ``period`` > 0 (a sampled controller's) the base's orientation, the wheels' speeds and
    the unloading switch are sampled at the ticks (and at t = 0) and held, so the forces change
    only when the controller's command or the samples do, once per tick. With ``period`` 0 (a
    continuous controller's) the forces follow the inputs, and the unloading switch is not
    available.
    """

    def __init__(
        self,
        *,
        positions: Sequence[Sequence[float]],
        directions: Sequence[Sequence[float]],
        max_force: float,
        period: float,
        base_body_index: BodyIndex,
        rows: Sequence[int] = (),
        unloading: WheelUnloading | None = None,
    ):
        """Thruster i sits at ``positions[i]`` and pushes along ``directions[i]`` (base frame)
        up to ``max_force`` [N]; ``base_body_index`` is the base's body in ``body_poses``;
        ``rows`` the wrench rows of ``wrench_command``; ``unloading`` the wheels and the policy
        (None: no unloading, no ``wheel_state`` input)."""
        super().__init__()
        self._A = thrust_matrix(positions=positions, directions=directions)
        self._damped = damped_thrust_matrix(self._A)
        self._last = (b"", None)  # the last (wrench and R_WB, forces) allocated
        self._max_force = check_number("max_force", max_force, minimum=0.0, inclusive=False)
        self._period = check_number("period", period, minimum=0.0, inclusive=True, unit=" s")
        self._rows = [int(j) for j in rows]
        if not set(self._rows) <= set(range(6)) or len(set(self._rows)) != len(self._rows):
            raise ValueError(f"rows = {list(rows)!r}; expected distinct indices in 0..5")
        self._base = base_body_index
        self._unload = unloading is not None
        n = self._A.shape[1]
        if self._rows:
            self._command = self.DeclareVectorInputPort("wrench_command", len(self._rows))
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        if self._unload:
            if self._period == 0:
                raise ValueError("unloading needs period > 0 (its switch is sampled)")
            self._axes = np.asarray(unloading.axes, dtype=float).reshape(-1, 3)
            self._wheel_inertia = check_number(
                "inertia", unloading.inertia, minimum=0.0, inclusive=False
            )
            above = check_number("above", unloading.above, minimum=0.0, inclusive=False)
            max_speed = check_number("max_speed", unloading.max_speed, minimum=0, inclusive=False)
            self._on_above = above * max_speed  # [rad/s]
            self._off_below = self._on_above / 2
            self._unload_rate = check_number("rate", unloading.rate, minimum=0.0, inclusive=False)
            self._torque_limits = pure_torque_limits(self._A, self._max_force)
            if self._torque_limits.min() <= 0:
                axis = "xyz"[int(np.argmin(self._torque_limits))]
                raise ValueError(
                    f"the thrusters make no pure torque about the base's {axis} axis; "
                    "unloading needs all three"
                )
            self._wheels = self.DeclareVectorInputPort("wheel_state", 2 * len(self._axes))
        if self._period > 0:  # [R_WB (9), h_w in B (3), unloading (1)], sampled
            self._held = self.DeclareDiscreteState(np.r_[np.eye(3).ravel(), np.zeros(4)])
            self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._tick)
            sources = {self.xd_ticket()} | (
                {self._command.ticket()} if self._rows else set()
            )  # not time, not the plant's state: once per tick
        else:
            sources = {self.all_sources_ticket()}
        self._wrench = self.DeclareVectorOutputPort(
            "base_wrench", 6, self._calc_wrench, prerequisites_of_calc=sources
        )
        self._forces = self.DeclareVectorOutputPort(
            "thrust_command",
            n,
            self._calc_forces,
            prerequisites_of_calc=sources,
        )

    # The samples.
    def _sample(self, context, unloading: float) -> np.ndarray:
        """[R_WB, h_w (B), the unloading switch] at ``context``, the switch from ``unloading``
        (its value before) and the wheels' fastest speed."""
        R_WB = self._poses.Eval(context)[int(self._base)].rotation().matrix()
        h_B, switch = np.zeros(3), 0.0
        if self._unload:
            speeds = self._wheels.Eval(context)[len(self._axes) :]
            h_B = self._wheel_inertia * self._axes.T @ speeds
            fastest = np.abs(speeds).max()
            switch = float(fastest > self._on_above or (unloading and fastest >= self._off_below))
        return np.r_[R_WB.ravel(), h_B, switch]

    def _initialize(self, context, state) -> None:
        state.get_mutable_vector(self._held).SetFromVector(self._sample(context, 0.0))

    def _tick(self, context, state) -> None:
        unloading = context.get_discrete_state(self._held).get_value()[-1]
        state.get_mutable_vector(self._held).SetFromVector(self._sample(context, unloading))

    # The outputs.
    def _held_sample(self, context) -> np.ndarray:
        if self._period > 0:
            return context.get_discrete_state(self._held).get_value()
        return self._sample(context, 0.0)

    def _calc_wrench(self, context, output: BasicVector) -> None:
        wrench = np.zeros(6)
        if self._rows:
            wrench[self._rows] = self._command.Eval(context)
        sample = self._held_sample(context)
        if self._unload and sample[-1]:
            R_WB = sample[:9].reshape(3, 3)
            tau_B = -self._unload_rate * sample[9:12]  # against the wheels' momentum
            usage = np.abs(tau_B / self._torque_limits).sum()
            wrench[:3] += R_WB @ (tau_B / max(1.0, usage))  # within a pure torque's reach
        output.SetFromVector(wrench)

    def _calc_forces(self, context, output: BasicVector) -> None:
        wrench = self._wrench.Eval(context)
        R_WB = self._held_sample(context)[:9]
        key = wrench.tobytes() + R_WB.tobytes()
        if key != self._last[0]:  # Drake recomputes at every integrator stage (its input's
            # source depends on time), while the held values change only at the ticks
            forces = np.zeros(self._A.shape[1])
            if wrench.any():
                R_WB = R_WB.reshape(3, 3)
                w_B = np.concatenate([R_WB.T @ wrench[:3], R_WB.T @ wrench[3:]])
                forces = allocation_forces(self._damped, w_B, self._max_force)
            self._last = (key, forces)
        output.SetFromVector(self._last[1])


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = ["ThrustAllocation", "WheelUnloading", "pure_torque_limits"]
