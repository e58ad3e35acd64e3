"""Actuators on the base that make the free-floating satellite free-flying: reaction wheels
(spinning discs inside the plant, with their torque and speed limits).

Nothing here is on by default: a plant has wheels only when :func:`add_reaction_wheels` is
passed to ``plant.add_satellite``/``plant.make_satellite_plant`` (``before_finalize``).

The wheels are bodies of the plant on revolute joints in the base, so Drake's dynamics carry
the gyroscopic coupling and the wheels' momentum; nothing here writes their equations. Wheel
settings are the issue's ``reaction_wheels: {axes, inertia, max_torque, max_speed}``: ``axes``
and ``inertia`` go to :func:`add_reaction_wheels`, ``max_torque`` and ``max_speed`` to
:class:`WheelLimits`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    Joint,
    ModelInstanceIndex,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.framework import BasicVector, LeafSystem

from ffsat_drake.plant import BASE_BODY
from ffsat_drake.util import is_finite, is_integer

#: The model instance that holds the wheels (its own actuation input and state output ports).
WHEELS_INSTANCE = "reaction_wheels"
#: The i-th wheel's body, joint and actuator are all named ``f"{WHEEL_PREFIX}{i}"``.
WHEEL_PREFIX = "wheel_"
DEFAULT_WHEEL_MASS = 2.0
"""Each wheel's mass [kg]. A uniform thin disc of 2 kg with the issue's axial inertia
0.05 kg m² has the radius √(2 I / m) = 0.22 m: it fits in the paper's 0.5 m cube."""

_UNIT_TOLERANCE = 1e-6


def _unit_vectors(name: str, vectors) -> np.ndarray:
    """``vectors`` as an (n, 3) array of unit vectors (normalised to rounding); ValueError
    unless each is a finite 3-vector of norm 1 within 1e-6."""
    array = np.asarray(vectors, dtype=float) if _is_numeric(vectors) else None
    if array is None or array.ndim != 2 or array.shape[1] != 3 or len(array) == 0:
        raise ValueError(f"{name} = {vectors!r}; expected a non-empty list of 3-vectors")
    norms = np.linalg.norm(array, axis=1)
    bad = np.flatnonzero(~np.isfinite(norms) | (np.abs(norms - 1.0) > _UNIT_TOLERANCE))
    if len(bad):
        raise ValueError(
            f"{name}[{bad[0]}] = {array[bad[0]].tolist()}; expected a unit vector (norm 1 within "
            f"{_UNIT_TOLERANCE:g})"
        )
    return array / norms[:, None]


def _is_numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def _positive(name: str, value) -> float:
    if not (is_finite(value) and value > 0):
        raise ValueError(f"{name} = {value!r}; expected a finite number > 0")
    return float(value)


# --- Reaction wheels -----------------------------------------------------------------------


def add_reaction_wheels(
    plant: MultibodyPlant,
    *,
    axes: Sequence[Sequence[float]],
    inertia: float,
    transverse_inertia: float | None = None,
    mass: float = DEFAULT_WHEEL_MASS,
    base_body: str = BASE_BODY,
) -> ModelInstanceIndex:
    """Adds to the not-yet-finalised ``plant`` one reaction wheel per row of ``axes`` (unit
    vectors in the base frame B) and returns their model instance (:data:`WHEELS_INSTANCE`).

    Wheel i is a rigid disc ``wheel_i`` of ``mass`` [kg] with its centre of mass at the base's
    (the model's default; the base and its wheels then keep the base's centre of mass, while
    the system's moves towards it by the wheels' mass), axial moment ``inertia`` [kg m²] and
    transverse moment ``transverse_inertia`` (default ``inertia / 2``, a thin disc), on a
    revolute joint ``wheel_i`` about axis i in the base, driven by the joint actuator
    ``wheel_i`` (no damping, no effort limit: :class:`WheelLimits` limits the torque). The
    joint's rate is the wheel's speed relative to the base; the reaction of its torque acts on
    the base. The wheels are actuated revolute joints, so ``plant.check_robot`` accepts them,
    and ``plant.joint_names``, ``actuated_joints`` and the state indices list them after the
    robot's joints. Signature ``(plant, **settings)``: pass it to ``add_satellite`` as
    ``before_finalize=functools.partial(add_reaction_wheels, axes=..., inertia=...)``.
    """
    if plant.is_finalized():
        raise ValueError("plant is finalised; add the reaction wheels before plant.Finalize()")
    axes = _unit_vectors("axes", axes)
    I_axial = _positive("inertia", inertia)
    I_transverse = _positive(
        "transverse_inertia", I_axial / 2 if transverse_inertia is None else transverse_inertia
    )
    if I_axial > 2 * I_transverse:  # the triangle inequality I_axial <= 2 I_transverse
        raise ValueError(
            f"transverse_inertia = {I_transverse!r}; expected >= inertia / 2 = {I_axial / 2!r} "
            "(no rigid body has an axial moment above twice its transverse one)"
        )
    mass = _positive("mass", mass)
    if not plant.HasBodyNamed(base_body):
        raise ValueError(f"base_body = {base_body!r}; the plant has no body of that name")
    base = plant.GetBodyByName(base_body)
    p_BoBcm_B = base.default_com()
    instance = plant.AddModelInstance(WHEELS_INSTANCE)
    for i, a in enumerate(axes):
        name = f"{WHEEL_PREFIX}{i}"
        # About the wheel's centre, in its frame W (= the mount frame at q = 0).
        I_WWcm_W = UnitInertia.AxiallySymmetric(I_axial / mass, I_transverse / mass, a)
        wheel = plant.AddRigidBody(
            name, instance, SpatialInertia(mass, np.zeros(3), I_WWcm_W, skip_validity_check=False)
        )
        mount = plant.AddFrame(
            FixedOffsetFrame(f"{name}_mount", base.body_frame(), RigidTransform(p_BoBcm_B))
        )
        joint = plant.AddJoint(RevoluteJoint(name, mount, wheel.body_frame(), a, damping=0.0))
        plant.AddJointActuator(name, joint)
    return instance


def wheels_instance(plant: MultibodyPlant) -> ModelInstanceIndex | None:
    """The model instance of the plant's reaction wheels, or None if it has none."""
    if not plant.HasModelInstanceNamed(WHEELS_INSTANCE):
        return None
    return plant.GetModelInstanceByName(WHEELS_INSTANCE)


def wheel_joints(plant: MultibodyPlant) -> list[Joint]:
    """The wheels' joints, in actuator order (empty if the plant has no wheels)."""
    instance = wheels_instance(plant)
    if instance is None:
        return []
    return [plant.get_joint(i) for i in plant.GetActuatedJointIndices(instance)]


class WheelLimits(LeafSystem):
    """The wheels' torque and speed limits, between a wheel-torque command and the plant.

    .. pydrake_system::

        name: WheelLimits
        input_ports:
        - torque_command
        - wheel_state
        output_ports:
        - torque
        - at_limit

    ``torque_command`` (n) is the commanded torque; ``wheel_state`` (2n) is
    [q_w; v_w], the wheels' angles and speeds relative to the base, as
    ``plant.get_state_output_port(wheels_instance(plant))`` gives it. ``torque`` is the command
    clipped to [-``max_torque``, ``max_torque``] [N m], and zero in the direction that would
    spin a wheel faster once its speed |v_w| has reached ``max_speed`` [rad/s] (the other
    direction still acts: a saturated wheel can be slowed down). ``at_limit`` is 1.0 for each
    wheel whose command a limit changed, 0.0 otherwise (for logging). Connect ``torque`` to
    ``plant.get_actuation_input_port(wheels_instance(plant))``.

    The speed limit switches the torque at |v_w| = ``max_speed``: an error-controlled
    integrator finds the switch (a step across it is rejected and shortened), so a wheel stops
    at ``max_speed`` to the integrator's accuracy.
    """

    def __init__(self, *, num_wheels: int, max_torque: float, max_speed: float):
        super().__init__()
        if not (is_integer(num_wheels) and num_wheels > 0):
            raise ValueError(f"num_wheels = {num_wheels!r}; expected an integer > 0")
        self._n = int(num_wheels)
        self._max_torque = _positive("max_torque", max_torque)
        self._max_speed = _positive("max_speed", max_speed)
        self._command = self.DeclareVectorInputPort("torque_command", num_wheels)
        self._state = self.DeclareVectorInputPort("wheel_state", 2 * num_wheels)
        self._torque = self.DeclareVectorOutputPort("torque", num_wheels, self._calc_torque)
        self._at_limit = self.DeclareVectorOutputPort("at_limit", num_wheels, self._calc_at_limit)

    def _limited(self, context) -> tuple[np.ndarray, np.ndarray]:
        command = self._command.Eval(context)
        speed = self._state.Eval(context)[self._n :]
        upper = np.where(speed >= self._max_speed, 0.0, self._max_torque)
        lower = np.where(speed <= -self._max_speed, 0.0, -self._max_torque)
        return command, np.clip(command, lower, upper)

    def _calc_torque(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._limited(context)[1])

    def _calc_at_limit(self, context, output: BasicVector) -> None:
        command, torque = self._limited(context)
        output.SetFromVector((torque != command).astype(float))
