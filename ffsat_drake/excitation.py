"""The joint motion that makes a held object's inertial parameters observable
(``identification``): a short excitation that starts and ends at rest, as a source to add to a
joint reference, and the states the robot passes through when its joints follow it with the
base free (to check, before anything runs, that it observes every parameter).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, LeafSystem

from ffsat_drake.plant import (
    base_velocity_indices,
    check_plant,
    joint_position_indices,
    joint_velocity_indices,
)
from ffsat_drake.util import check_number, is_integer


class JointExcitation:
    """A short joint motion that starts and ends at rest: for joint j and s = (t − start) /
    duration in [0, 1],

        Δq_j(t) = (a / 2) sin²(π s) (sin(2π (j + 1) s) + sin(2π (j + 1 + n) s)),

    zero outside (j = 0 … n − 1). Every joint moves at two frequencies of its own (no two joints
    share one),
    |Δq_j| ≤ a; Δq, Δq̇ and Δq̈ are 0 at both ends (the window and the whole periods), so it
    joins the reference smoothly: added to the joint reference, it ends where the reference
    was. The grasp it keeps is that of ``plant.attach_payload`` (a composite body, a weld): the
    motion cannot break it; the forces a real gripper would feel are not checked here."""

    def __init__(self, *, num_joints: int, start: float, duration: float, amplitude: float):
        if not (is_integer(num_joints) and num_joints >= 1):
            raise ValueError(f"num_joints = {num_joints!r}; expected an integer >= 1")
        self._n = int(num_joints)
        self._start = check_number("start", start, minimum=0.0, inclusive=True, unit=" s")
        self._duration = check_number("duration", duration, minimum=0.0, inclusive=False, unit=" s")
        self._amplitude = check_number(
            "amplitude", amplitude, minimum=0.0, inclusive=False, unit=" rad"
        )

    @property
    def num_joints(self) -> int:
        return self._n

    @property
    def start(self) -> float:
        return self._start

    @property
    def duration(self) -> float:
        return self._duration

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Δq, Δq̇, Δq̈) at time t [s] (n each)."""
        T = self._duration
        s = (t - self._start) / T
        if not 0.0 < s < 1.0:
            return np.zeros(self._n), np.zeros(self._n), np.zeros(self._n)
        # w = sin²(πs) and its derivatives in s.
        w = np.sin(np.pi * s) ** 2
        dw = np.pi * np.sin(2 * np.pi * s)
        ddw = 2 * np.pi**2 * np.cos(2 * np.pi * s)
        k = 2 * np.pi * np.array([[j + 1, j + 1 + self._n] for j in range(self._n)], dtype=float)
        f = np.sin(k * s).sum(axis=1)
        df = (k * np.cos(k * s)).sum(axis=1)
        ddf = (-(k**2) * np.sin(k * s)).sum(axis=1)
        a = 0.5 * self._amplitude
        return (
            a * w * f,
            a * (dw * f + w * df) / T,
            a * (ddw * f + 2 * dw * df + w * ddf) / T**2,
        )


class ExcitationSource(LeafSystem):
    """A :class:`JointExcitation` as a source, to add to a joint reference.

    .. pydrake_system::

        name: ExcitationSource
        output_ports:
        - joint_offset
        - joint_acceleration

    ``joint_offset`` is (Δq, Δq̇) (2n, a joint servo's desired-state layout), and
    ``joint_acceleration`` Δq̈ (n), at the context's time."""

    def __init__(self, *, excitation: JointExcitation):
        LeafSystem.__init__(self)
        self._excitation = excitation
        n = excitation.num_joints
        self._offset_output = self.DeclareVectorOutputPort(
            "joint_offset",
            2 * n,
            lambda context, output: output.SetFromVector(
                np.concatenate(excitation(context.get_time())[:2])
            ),
            prerequisites_of_calc={self.time_ticket()},
        )
        self._acceleration_output = self.DeclareVectorOutputPort(
            "joint_acceleration",
            n,
            lambda context, output: output.SetFromVector(excitation(context.get_time())[2]),
            prerequisites_of_calc={self.time_ticket()},
        )

    def get_joint_offset_output_port(self):
        return self._offset_output

    def get_joint_acceleration_output_port(self):
        return self._acceleration_output


def planned_states(
    plant: MultibodyPlant,
    context: Context,
    excitation: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]],
    times: Sequence[float],
    *,
    step: float = 0.01,
) -> list[np.ndarray]:
    """The states x = [q; v] the robot passes through at ``times`` when its joints follow
    ``context``'s joint positions plus ``excitation`` (a :class:`JointExcitation`, or any
    function of t giving (Δq, Δq̇, Δq̈)) from ``context``'s state at rest, the
    base moving as zero momentum makes it (v_b = J_b q̇_r, J_b = −H_b⁻¹ H_bm, ``gjm``); ``context``'s
    mass properties are the model it is planned with (the robot and a guess of the payload).
    The base pose is integrated by the classical Runge-Kutta method at ``step`` [s]
    (the excitation's fastest component has a period of duration / (2n))."""
    check_plant(plant)
    context = context.Clone()
    q_r0 = plant.GetPositions(context)[joint_position_indices(plant)]
    joint_q, joint_v = joint_position_indices(plant), joint_velocity_indices(plant)
    base_v = base_velocity_indices(plant)
    B = plant.MakeActuationMatrix()

    def velocities(t: float, q: np.ndarray) -> np.ndarray:
        dq, dqdot, _ = excitation(t)
        q = q.copy()
        q[joint_q] = q_r0 + dq
        plant.SetPositions(context, q)
        M = plant.CalcMassMatrix(context)
        J_b = -np.linalg.solve(M[np.ix_(base_v, base_v)], (M @ B)[base_v])
        v = np.zeros(plant.num_velocities())
        v[joint_v] = dqdot
        v[base_v] = J_b @ dqdot
        return q, v

    def qdot(t: float, q: np.ndarray) -> np.ndarray:
        q, v = velocities(t, q)
        return plant.MapVelocityToQDot(context, v)

    q = plant.GetPositions(context).copy()
    step = check_number("step", step, minimum=0.0, inclusive=False, unit=" s")
    t, states = 0.0, []
    for t_k in sorted(times):
        while t < t_k - 1e-12:
            h = min(step, t_k - t)
            k1 = qdot(t, q)
            k2 = qdot(t + h / 2, q + h / 2 * k1)
            k3 = qdot(t + h / 2, q + h / 2 * k2)
            k4 = qdot(t + h, q + h * k3)
            q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
        states.append(np.concatenate(velocities(t, q)))
    return states


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = ["ExcitationSource", "JointExcitation", "planned_states"]
