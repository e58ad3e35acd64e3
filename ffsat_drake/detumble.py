"""After the grasp (issue #31, points 4 and 5): the controller's model takes the held object, a
joint-space hold law stops the object's motion relative to the base (and, with reaction wheels,
the stack's rotation), and the capture's last phase change, detumble -> hold.

Once the weld holds, the end-effector frame E and the grapple frame H coincide, axes included,
so the object is a payload rigidly held at E: its mass properties about H's origin, in H
(:func:`held_object_parameters`, the 10 parameters π of ``identification``), are what the
controller's model must add to E's body. :class:`HeldObjectModel` gives them, from the
capture's phase (a discrete state: the model change lives in the Simulator's context), on the
``payload_model`` port that the controllers already read (``payload_model.PayloadModelInput``).

:class:`DetumbleLaw` passes the approach law's torque on until the grasp and then computes its
own, on its own model of the robot (with the object, through the same port). The plant
M v̇ + C v = B u (zero gravity), v = [ω_WB, v_WB, q̇]: the law chooses the accelerations of k
of the velocities, S v̇ = a, and solves S M⁻¹ B u = a + S M⁻¹ C v for u (least squares if k
differs from the number of actuators). S picks

- the arm's joint rates, with a = −Kd q̇_r − Kp (q_r − q_hold), q_hold the joints at the last
  tick before the grasp: exact feedback linearisation of the joints with the base free, so
  q_r − q_hold obeys q̈ + Kd q̇ + Kp q = 0 with the model exact, and the torques that hold the
  arm rigid against the stack's spin are part of u;
- and, with reaction wheels, the base's angular velocity ω_WB, with a = −Kd ω_WB: the wheels
  take the stack's angular momentum and its rotation decays at Kd.

Without wheels nothing can change the stack's momentum (no external force acts): the joints
come to rest and the stack then turns as one rigid body, ω = I_stack⁻¹ L. Kp = ω_n² and
Kd = 2 ω_n (critically damped, ω_n = ``bandwidth``).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem, ValueProducer

from ffsat_drake.actuators import arm_joints, wheels_instance
from ffsat_drake.capture import DETUMBLE, GRASP, HOLD, CapturePhase
from ffsat_drake.identification import NUM_PARAMETERS, parameters_of
from ffsat_drake.payload_model import PayloadModelInput
from ffsat_drake.plant import base_velocity_indices, new_model_context
from ffsat_drake.util import check_number


def held_object_parameters(
    M_TTo_T: SpatialInertia, X_TH: RigidTransform, *, inertia_error: float = 0.0
) -> np.ndarray:
    """π (10, ``identification.PARAMETER_NAMES``) of the object T held at the grapple frame H:
    its spatial inertia about H's origin, expressed in H (a payload at the end-effector frame,
    which the weld makes coincide with H). ``M_TTo_T`` is the body's spatial inertia about its
    origin in its frame, ``X_TH`` H's pose in T; ``inertia_error`` scales the rotational inertia
    about the centre of mass by 1 + ``inertia_error`` (the mass and the centre of mass stay)."""
    scale = 1.0 + check_number("inertia_error", inertia_error, minimum=-1.0, inclusive=False)
    p_TTcm = M_TTo_T.get_com()
    I_Tcm_T = M_TTo_T.Shift(p_TTcm).CalcRotationalInertia().CopyToFullMatrix3() * scale
    I_cm = RotationalInertia(*np.diag(I_Tcm_T), I_Tcm_T[0, 1], I_Tcm_T[0, 2], I_Tcm_T[1, 2])
    M = SpatialInertia.MakeFromCentralInertia(M_TTo_T.get_mass(), p_TTcm, I_cm)
    return parameters_of(M.Shift(X_TH.translation()).ReExpress(X_TH.rotation().inverse()))


class HeldObjectModel(LeafSystem):
    """The payload a controller's model holds: none before the grasp, the held object from it.

    .. pydrake_system::

        name: HeldObjectModel
        input_ports:
        - phase
        output_ports:
        - payload_model

    ``phase`` is ``capture.CapturePhase``'s; ``payload_model`` is NaN (no payload) while it is
    below ``capture.GRASP`` and ``parameters`` (π, 10: :func:`held_object_parameters`) from
    then on."""

    def __init__(self, *, parameters: np.ndarray):
        LeafSystem.__init__(self)
        self._parameters = np.asarray(parameters, dtype=float).copy()
        if self._parameters.shape != (NUM_PARAMETERS,):
            raise ValueError(f"parameters has shape {self._parameters.shape}; expected (10,)")
        self._phase = self.DeclareVectorInputPort("phase", 1)
        self.DeclareVectorOutputPort("payload_model", NUM_PARAMETERS, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        held = self._phase.Eval(context)[0] >= GRASP
        output.SetFromVector(self._parameters if held else np.full(NUM_PARAMETERS, np.nan))


class DetumbleLaw(LeafSystem):
    """The approach law's torque until the grasp, the hold law (the module's docstring) after.

    .. pydrake_system::

        name: DetumbleLaw
        input_ports:
        - estimated_state
        - approach_actuation
        - phase
        - payload_model
        output_ports:
        - actuation

    ``estimated_state`` is the robot's [q; v] (``plant``'s, the controller's model),
    ``approach_actuation`` the approach law's u, ``phase`` ``capture.CapturePhase``'s and
    ``payload_model`` the held object's π (:class:`HeldObjectModel`) at ``frame``.
    ``actuation`` (``plant.num_actuators()``) is ``approach_actuation`` while ``phase`` is below
    ``capture.GRASP``, then the hold law at the current inputs (evaluated once per plant step:
    the discrete plant samples it). q_hold, a discrete state, follows the measured joints at
    every tick (``period``) before the grasp and keeps its value from then on."""

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        frame: str,
        bandwidth: float,
        period: float,
        plant_context: Context | None = None,
    ):
        LeafSystem.__init__(self)
        omega = check_number("bandwidth", bandwidth, minimum=0.0, inclusive=False, unit=" rad/s")
        check_number("period", period, minimum=0.0, inclusive=False, unit=" s")
        self._plant, self._kp, self._kd = plant, omega**2, 2.0 * omega
        self._B = plant.MakeActuationMatrix()
        wheels = wheels_instance(plant)
        arm = arm_joints(plant)
        self._arm_q = np.array([j.position_start() for j in arm])
        self._arm_v = np.array([j.velocity_start() for j in arm])
        self._base_w = base_velocity_indices(plant)[:3]
        self._rows = np.concatenate(
            [self._arm_v, self._base_w if wheels is not None else []]
        ).astype(int)
        nq = plant.num_positions()
        self._state = self.DeclareVectorInputPort("estimated_state", plant.num_multibody_states())
        self._approach = self.DeclareVectorInputPort("approach_actuation", plant.num_actuators())
        self._phase = self.DeclareVectorInputPort("phase", 1)
        self._payload_model = PayloadModelInput(
            self, plant=plant, frame=frame, model_context=plant_context
        )
        self._q_hold = self.DeclareDiscreteState(len(arm))
        self._nq = nq

        def latch(context: Context, state) -> None:
            if self._phase.Eval(context)[0] < GRASP:
                state.set_value(self._q_hold, self._state.Eval(context)[self._arm_q])

        self.DeclareInitializationDiscreteUpdateEvent(latch)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period, offset_sec=0.0, update=latch)
        self._model = self.DeclareCacheEntry(
            "the law's plant context",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(
                    _ModelContext(new_model_context(plant, plant_context))
                ),
                calc=lambda context, value: None,
            ),
            prerequisites_of_calc={self.nothing_ticket()},
        )
        self.DeclareVectorOutputPort("actuation", plant.num_actuators(), self._calc)

    def hold_torque(self, context: Context) -> np.ndarray:
        """The hold law's u at the inputs in ``context`` (whatever the phase)."""
        plant, x = self._plant, self._state.Eval(context)
        plant_context = self._model.Eval(context).context
        plant.SetPositionsAndVelocities(plant_context, x)
        self._payload_model.apply(context, plant_context)
        M = plant.CalcMassMatrix(plant_context)
        Minv_B_c = np.linalg.solve(M, np.column_stack([self._B, plant.CalcBiasTerm(plant_context)]))
        v = x[self._nq :]
        q_error = x[self._arm_q] - context.get_discrete_state(self._q_hold).value()
        a = -self._kd * v[self._rows]
        a[: len(self._arm_q)] -= self._kp * q_error
        G, Minv_c = Minv_B_c[self._rows, :-1], Minv_B_c[self._rows, -1]
        return np.linalg.lstsq(G, a + Minv_c, rcond=None)[0]

    def _calc(self, context: Context, output: BasicVector) -> None:
        if self._phase.Eval(context)[0] < GRASP:
            output.SetFromVector(self._approach.Eval(context))
        else:
            output.SetFromVector(self.hold_torque(context))


class _ModelContext:
    """A cache value holding the law's plant context (a context's Clone clones it)."""

    def __init__(self, context: Context):
        self.context = context

    def __deepcopy__(self, memo):
        return _ModelContext(self.context.Clone())


class RestMonitor:
    """A Simulator monitor that moves ``phase`` from detumble to hold once the arm's joint rates
    and, with reaction wheels, the base's angular velocity (the largest |q̇_r| and |ω_WB|) have
    stayed below ``rate`` [rad/s] for ``dwell`` [s] in the simulated ``plant`` (the true state:
    the phase says what happened, the law does not read it). A dwell of 1/ω_n of the hold law
    (``DetumbleLaw``) tells a settled arm from a joint rate passing through zero: under the
    exact law each joint's rate goes as (1 − ω_n t) e^(−ω_n t), through zero once, at
    ω_n t = 1, and then grows for 1/ω_n. ``below_since`` is the monitor's record of when the
    rates last went below (None: above)."""

    def __init__(self, *, plant: MultibodyPlant, phase: CapturePhase, rate: float, dwell: float):
        self._plant, self._phase = plant, phase
        self._rate = check_number("rate", rate, minimum=0.0, inclusive=False, unit=" rad/s")
        self._dwell = check_number("dwell", dwell, minimum=0.0, inclusive=True, unit=" s")
        self.below_since: float | None = None
        wheels = wheels_instance(plant)
        self._arm_v = np.array([j.velocity_start() for j in arm_joints(plant)])
        self._base_w = base_velocity_indices(plant)[:3] if wheels is not None else None

    def __call__(self, root: Context) -> EventStatus:
        context = self._phase.GetMyMutableContextFromRoot(root)
        if context.get_discrete_state(0).GetAtIndex(0) != DETUMBLE:
            return EventStatus.DidNothing()
        v = self._plant.GetVelocities(self._plant.GetMyContextFromRoot(root))
        rate = np.abs(v[self._arm_v]).max()
        if self._base_w is not None:
            rate = max(rate, np.linalg.norm(v[self._base_w]))
        t = root.get_time()
        if rate >= self._rate:
            self.below_since = None
            return EventStatus.DidNothing()
        if self.below_since is None:
            self.below_since = t
        if t - self.below_since < self._dwell * (1 - 1e-9):
            return EventStatus.DidNothing()
        self._phase.set_phase(context, HOLD)
        return EventStatus.Succeeded()


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = ["held_object_parameters", "HeldObjectModel", "DetumbleLaw", "RestMonitor"]
