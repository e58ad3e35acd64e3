"""Catching the object: a discrete (SAP) plant with the robot and the target, the weld grasp
switched on when the end effector meets the grapple frame, and the wrench it transmits.

The grasp is Drake's weld constraint between the end-effector frame E (on its body) and the
grapple frame H (on the target): it makes E and H coincide, with the same axes. It exists only
on a discrete plant solved by SAP, so :func:`add_capture_plant` builds one (zero gravity; the
paper's scenarios stay on their continuous plant, built elsewhere). The constraint is added
inactive; whether it is active is a parameter of the plant's context, which no other system
may write, so :func:`run_with_grasp` lets a Simulator monitor stop the run when the grasp
condition holds (:meth:`WeldGrasp.ready`), switches the weld on, and advances again.

A weld switched on across a gap closes it fast: SAP treats it as a near-rigid constraint, which
halves the gap every step (5 mm at 1 ms: 2.5 mm after one step, at 2.5 m/s), and the stack's
momentum changes by what the discrete scheme makes of that transient (measured for 5 mm at
1 ms: 3.7e-4 of the object's own angular momentum, ten times more at 0.1 ms; a matched grasp:
4e-7). Keep ``position_tolerance`` small against the step's motion.

Settings are the issue's ``capture: {grasp: !Weld {position_tolerance, velocity_tolerance},
contact: point | hydroelastic}``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import (
    ContactModel,
    ContactResults,
    DiscreteContactApproximation,
    MultibodyPlant,
)
from pydrake.multibody.tree import Frame, ModelInstanceIndex, MultibodyConstraintId, RigidBody
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, EventStatus, LeafSystem

from ffsat_drake.plant import BASE_BODY, END_EFFECTOR_FRAME, add_satellite
from ffsat_drake.target import GRAPPLE_FRAME, TARGET_BODY, add_target
from ffsat_drake.util import check_number, is_finite

#: The contact models of ``capture.contact``: Drake's point contact, or hydroelastic (with
#: point contact where a pair has no hydroelastic declaration).
CONTACT_MODELS = {
    "point": ContactModel.kPoint,
    "hydroelastic": ContactModel.kHydroelasticWithFallback,
}
DEFAULT_TIME_STEP = 1e-3
"""The capture plant's step [s]."""


@dataclass(frozen=True, kw_only=True)
class CapturePlant:
    """What :func:`add_capture_plant` built: the plant and its SceneGraph, the target's model
    instance and body, and the (inactive) weld."""

    plant: MultibodyPlant
    scene_graph: object
    target_instance: ModelInstanceIndex
    target_body: RigidBody
    grasp: WeldGrasp


def add_capture_plant(
    builder: DiagramBuilder,
    *,
    time_step: float = DEFAULT_TIME_STEP,
    contact: str = "point",
    robot_model_file: str | Path | None = None,
    base_body: str = BASE_BODY,
    end_effector_frame: str = END_EFFECTOR_FRAME,
    target_model_file: str | Path | None = None,
    target_body: str = TARGET_BODY,
    grapple_frame: str = GRAPPLE_FRAME,
    position_tolerance: float = 0.005,
    velocity_tolerance: float = 0.005,
    robot_before_finalize: Callable[[MultibodyPlant], object] | None = None,
) -> CapturePlant:
    """Adds to ``builder`` a discrete plant (step ``time_step`` [s], SAP, zero gravity) with the
    robot of ``robot_model_file`` (default the paper's; its free body ``base_body``) and the
    target of ``target_model_file`` (default ``models/target_box.sdf``) in its own model
    instance, and a weld constraint from the robot's ``end_effector_frame`` to the target's
    ``grapple_frame``. Drake makes a constraint active in every new context: switch it off at
    the start of a run with ``grasp.activate(plant_context, False)`` (after seeding, which
    resets parameters).
    ``contact`` is a key of :data:`CONTACT_MODELS`. ``robot_before_finalize`` adds the
    robot's own parts first (``builders.robot_args``: its reaction wheels). ValueError for a
    bad setting, before anything is built."""
    time_step = check_number("time_step", time_step, minimum=0.0, inclusive=False)
    if contact not in CONTACT_MODELS:
        raise ValueError(f"contact = {contact!r}; expected one of {sorted(CONTACT_MODELS)}")
    position_tolerance = check_number(
        "position_tolerance", position_tolerance, minimum=0.0, inclusive=False
    )
    velocity_tolerance = check_number(
        "velocity_tolerance", velocity_tolerance, minimum=0.0, inclusive=False
    )
    added = {}

    def before_finalize(plant: MultibodyPlant) -> None:
        if robot_before_finalize is not None:
            robot_before_finalize(plant)
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
        plant.set_contact_model(CONTACT_MODELS[contact])
        added["instance"] = add_target(
            plant, model_file=target_model_file, body=target_body, grapple_frame=grapple_frame
        )
        E = plant.GetFrameByName(end_effector_frame)
        H = plant.GetFrameByName(grapple_frame, added["instance"])
        added["weld"] = plant.AddWeldConstraint(
            E.body(), E.GetFixedPoseInBodyFrame(), H.body(), H.GetFixedPoseInBodyFrame()
        )

    plant, scene_graph = add_satellite(
        builder,
        time_step=time_step,
        model_file=robot_model_file,
        base_body=base_body,
        frames=(end_effector_frame,),
        before_finalize=before_finalize,
        other_free_bodies=(target_body,),
    )
    instance = added["instance"]
    grasp = WeldGrasp(
        plant=plant,
        constraint=added["weld"],
        end_effector=plant.GetFrameByName(end_effector_frame),
        grapple=plant.GetFrameByName(grapple_frame, instance),
        position_tolerance=position_tolerance,
        velocity_tolerance=velocity_tolerance,
    )
    return CapturePlant(
        plant=plant,
        scene_graph=scene_graph,
        target_instance=instance,
        target_body=plant.GetBodyByName(target_body, instance),
        grasp=grasp,
    )


@dataclass(frozen=True, kw_only=True)
class WeldGrasp:
    """The weld between the end-effector frame E and the grapple frame H, and its condition:
    |p_EH| <= ``position_tolerance`` [m] and |v_EH| <= ``velocity_tolerance`` [m/s] (H's origin
    relative to E, the translational part; the weld also aligns the axes, which the condition
    does not check)."""

    plant: MultibodyPlant
    constraint: MultibodyConstraintId
    end_effector: Frame
    grapple: Frame
    position_tolerance: float
    velocity_tolerance: float

    def errors(self, context: Context) -> tuple[float, float]:
        """(|p_EH| [m], |v_EH| [m/s]) in the plant ``context``."""
        E, H = self.end_effector, self.grapple
        p_EH = H.CalcPose(context, E).translation()
        v_EH = H.CalcSpatialVelocity(context, E, E).translational()
        return float(np.linalg.norm(p_EH)), float(np.linalg.norm(v_EH))

    def ready(self, context: Context) -> bool:
        """The grasp condition holds in the plant ``context``."""
        return self.within(*self.errors(context))

    def within(self, position_error: float, velocity_error: float) -> bool:
        """Whether these errors (:meth:`errors`) meet the grasp condition."""
        return (
            position_error <= self.position_tolerance and velocity_error <= self.velocity_tolerance
        )

    def is_active(self, context: Context) -> bool:
        return self.plant.GetConstraintActiveStatus(context, self.constraint)

    def activate(self, context: Context, active: bool = True) -> None:
        """Switches the weld on (or off) in the plant ``context``."""
        self.plant.SetConstraintActiveStatus(context, self.constraint, active)


def run_with_grasp(simulator: Simulator, grasp: WeldGrasp, *, end_time: float) -> float | None:
    """Advances ``simulator`` (its root system holds ``grasp.plant``) to ``end_time``, switching
    the weld on at the first step after which the grasp condition holds (a monitor stops the
    run there; the weld's status is a plant parameter, written between two advances). Returns
    the grasp time, or None if the condition never held or the weld was already on (then it
    just advances).
    """
    now = simulator.get_context().get_time()
    if not (is_finite(end_time) and end_time >= now):
        raise ValueError(f"end_time = {end_time!r}; expected a finite time >= now ({now} s)")
    root = simulator.get_system()
    plant_context = grasp.plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    if grasp.is_active(plant_context):
        simulator.AdvanceTo(end_time)
        return None

    def monitor(root_context: Context) -> EventStatus:
        if grasp.ready(grasp.plant.GetMyContextFromRoot(root_context)):
            return EventStatus.ReachedTermination(root, "grasp condition holds")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    try:
        status = simulator.AdvanceTo(end_time)
    finally:
        simulator.clear_monitor()
    if not status.reason() == status.ReturnReason.kReachedTerminationCondition:
        return None
    grasp.activate(plant_context)
    t_grasp = simulator.get_context().get_time()
    simulator.AdvanceTo(end_time)
    return t_grasp


def net_spatial_force_on(plant: MultibodyPlant, context: Context, body: RigidBody) -> np.ndarray:
    """F_Bcm_W, the net spatial force on ``body`` about its centre of mass, in world, as a
    6-vector (torque, force): I α + ω × I ω and m a_Bcm from the plant's body accelerations (on
    a discrete plant, the last step's (v_next - v) / h). On a held target with no contact it is
    the grasp's wrench (Drake has no output port for constraint forces); with contact it
    includes the contact forces, which :func:`contact_force_on` reads alone."""
    A_WB = plant.get_body_spatial_accelerations_output_port().Eval(context)[body.index()]
    V_WB = plant.EvalBodySpatialVelocityInWorld(context, body)
    X_WB = plant.EvalBodyPoseInWorld(context, body)
    M_BBo_B = body.CalcSpatialInertiaInBodyFrame(context)
    p_BoBcm_W = X_WB.rotation() @ M_BBo_B.get_com()
    R_WB = X_WB.rotation().matrix()
    I_W = (
        R_WB @ M_BBo_B.Shift(M_BBo_B.get_com()).CalcRotationalInertia().CopyToFullMatrix3() @ R_WB.T
    )
    w, alpha = V_WB.rotational(), A_WB.rotational()
    a_cm = A_WB.Shift(p_BoBcm_W, w).translational()
    torque = I_W @ alpha + np.cross(w, I_W @ w)
    return np.concatenate([torque, M_BBo_B.get_mass() * a_cm])


def contact_force_on(plant: MultibodyPlant, context: Context, body: RigidBody) -> np.ndarray:
    """f_B_W, the sum of the contact forces on ``body`` in world [N] (3-vector), from the
    plant's ``contact_results`` output (:func:`sum_contact_forces`). Forces of the weld are
    not contact forces: see :func:`net_spatial_force_on`."""
    results = plant.get_contact_results_output_port().Eval(context)
    inspector = plant.get_geometry_query_input_port().Eval(context).inspector()
    return sum_contact_forces(plant, results, body, inspector)


def sum_contact_forces(
    plant: MultibodyPlant, results: ContactResults, body: RigidBody, inspector
) -> np.ndarray:
    """f_B_W [N], the sum of the forces on ``body`` in ``results``: every point pair's
    ``contact_force()`` (the force on the pair's body B, so negated when ``body`` is its body
    A) and every hydroelastic surface's ``F_Ac_W`` (the force on the body of the surface's
    geometry M, negated for N's; ``inspector``, a SceneGraph inspector, names the bodies)."""
    f_B_W = np.zeros(3)
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        if body.index() in (info.bodyA_index(), info.bodyB_index()):
            f_B_W += info.contact_force() * (1 if info.bodyB_index() == body.index() else -1)
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        M, N = (
            plant.GetBodyFromFrameId(inspector.GetFrameId(geometry)).index()
            for geometry in (surface.id_M(), surface.id_N())
        )
        if body.index() in (M, N):
            f_B_W += info.F_Ac_W().translational() * (1 if M == body.index() else -1)
    return f_B_W


class ContactForce(LeafSystem):
    """The sum of the contact forces on one body of ``plant``, in world [N]
    (:func:`sum_contact_forces`), for a logger.

    .. pydrake_system::

        name: ContactForce
        input_ports:
        - contact_results
        output_ports:
        - contact_force

    Connect ``contact_results`` to the plant's ``contact_results`` output; ``inspector`` is
    the SceneGraph's model inspector (the geometries of a hydroelastic surface)."""

    def __init__(self, *, plant: MultibodyPlant, body: RigidBody, inspector):
        LeafSystem.__init__(self)
        self._plant, self._body, self._inspector = plant, body, inspector
        self._contact_results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self.DeclareVectorOutputPort("contact_force", 3, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        results = self._contact_results.Eval(context)
        output.SetFromVector(sum_contact_forces(self._plant, results, self._body, self._inspector))


#: The status of a run with a target that ends without holding it (``simulation.run_one``;
#: the campaigns count it done and measured): its results and metrics are kept (``captured``
#: 0), its error says how near it came (``capture_parts.missed_grasp``).
MISSED = "missed"

#: The capture's phases, logged as ``phase``: approaching (the weld off), grasping (the weld
#: switched on, its transient), detumbling (:data:`HOLD_STEPS` plant steps after the switch:
#: ``detumble.DetumbleLaw``), holding (the arm and, with wheels, the stack at rest:
#: ``detumble.RestMonitor``).
APPROACH, GRASP, DETUMBLE, HOLD = 0.0, 1.0, 2.0, 3.0
#: Plant steps after the weld's switch to "detumble": SAP halves a residual gap every step, so
#: ten steps leave 1e-3 of it.
HOLD_STEPS = 10


class CapturePhase(LeafSystem):
    """The capture's phase (:data:`APPROACH`, :data:`GRASP`, :data:`DETUMBLE`, :data:`HOLD`), a
    discrete state that :class:`GraspSwitch` (and ``detumble.RestMonitor``) write between two
    steps, as an output for a logger.

    .. pydrake_system::

        name: CapturePhase
        output_ports:
        - phase
    """

    def __init__(self):
        LeafSystem.__init__(self)
        self._phase = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("phase", self._phase)

    def set_phase(self, context: Context, phase: float) -> None:
        context.SetDiscreteState(self._phase, [phase])


class ClosestApproach:
    """How near the end effector came to a grasp before it (or by the end of a run without
    one), from the grasp errors seen at each step: ``t``, ``gap`` [m] and ``speed`` [m/s] at
    the smallest gap |p_EH|, and ``slowest`` [m/s], the smallest |v_EH| at a step where the
    gap was within the position tolerance (NaN if it never was). All NaN before any step."""

    def __init__(self):
        self.t = self.gap = self.speed = self.slowest = float("nan")

    def update(self, t: float, gap: float, speed: float, *, position_tolerance: float) -> None:
        if not gap >= self.gap:  # the first step (NaN) too
            self.t, self.gap, self.speed = t, gap, speed
        if gap <= position_tolerance and not speed >= self.slowest:
            self.slowest = speed

    def as_array(self) -> np.ndarray:
        """(t, gap, speed, slowest), as logged (``capture_closest``)."""
        return np.array([self.t, self.gap, self.speed, self.slowest])


class GraspSwitch:
    """A Simulator monitor (``simulator.set_monitor``, or one of ``simulate``'s) that switches
    the weld on after the first step at which the grasp condition holds
    (:meth:`WeldGrasp.ready`) and moves ``phase`` from approach to grasp, then to detumble
    :data:`HOLD_STEPS` plant steps later. The weld's status is a parameter of the plant's
    context that no system may write, so the monitor writes it between two steps, where
    :func:`run_with_grasp` writes it between two advances: the same state at the same time.
    It records the switch: ``event`` = (t, |p_EH|, |v_EH|) then, None before; and, for a run
    that ends without it, how near it came (:class:`ClosestApproach`, updated at every step
    before the switch)."""

    def __init__(self, *, grasp: WeldGrasp, phase: CapturePhase, time_step: float):
        self._grasp, self._phase = grasp, phase
        #: Seconds from the weld's switch to "detumble": :data:`HOLD_STEPS` plant steps.
        self.hold_after = HOLD_STEPS * time_step
        self.event: tuple[float, float, float] | None = None
        self.closest = ClosestApproach()

    def __call__(self, root: Context) -> EventStatus:
        plant = self._grasp.plant
        t = root.get_time()
        if self.event is None:
            plant_context = plant.GetMyContextFromRoot(root)
            if self._grasp.is_active(plant_context):
                return EventStatus.DidNothing()
            errors = self._grasp.errors(plant_context)
            self.closest.update(t, *errors, position_tolerance=self._grasp.position_tolerance)
            if not self._grasp.within(*errors):
                return EventStatus.DidNothing()
            self.event = (t, *errors)
            self._grasp.activate(plant.GetMyMutableContextFromRoot(root))
            self._set(root, GRASP)
        elif t >= self.event[0] + self.hold_after * (1 - 1e-9):
            self._set(root, DETUMBLE)
        return EventStatus.Succeeded()

    def _set(self, root: Context, phase: float) -> None:
        context = self._phase.GetMyMutableContextFromRoot(root)
        if context.get_discrete_state(0).GetAtIndex(0) < phase:  # phases only move on
            self._phase.set_phase(context, phase)


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "add_capture_plant",
    "CapturePlant",
    "WeldGrasp",
    "run_with_grasp",
    "contact_force_on",
    "sum_contact_forces",
    "ContactForce",
    "CapturePhase",
    "GraspSwitch",
    "ClosestApproach",
    "net_spatial_force_on",
]
