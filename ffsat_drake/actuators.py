"""Actuators on the base that make the free-floating satellite free-flying: reaction wheels
(spinning discs inside the plant, with their torque and speed limits) and thrusters (forces on
the base through the plant's applied spatial force input, their allocation and their
propellant).

Nothing here is on by default: a plant has wheels only when :func:`add_reaction_wheels` is
passed to ``plant.add_satellite``/``plant.make_satellite_plant`` (``before_finalize``), and a
diagram has thrusters only when a :class:`Thrusters` system is wired to the plant.

The wheels are bodies of the plant on revolute joints in the base, so Drake's dynamics carry
the gyroscopic coupling and the wheels' momentum; nothing here writes their equations. Wheel
settings are the issue's ``reaction_wheels: {axes, inertia, max_torque, max_speed}``: ``axes``
and ``inertia`` go to :func:`add_reaction_wheels`, ``max_torque`` and ``max_speed`` to
:class:`WheelLimits`. Thruster settings (``thrusters: {positions, directions, max_force}``) go
to :class:`Thrusters`, :func:`thrust_matrix` and :func:`allocate_thrust`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant, Propeller, PropellerInfo
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    Joint,
    ModelInstanceIndex,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Saturation
from scipy.optimize import lsq_linear, nnls

from ffsat_drake.plant import BASE_BODY, actuated_joints, check_plant
from ffsat_drake.util import check_number, is_integer

#: The model instance that holds the wheels (its own actuation input and state output ports).
WHEELS_INSTANCE = "reaction_wheels"
#: The i-th wheel's body, joint and actuator are all named ``f"{WHEEL_PREFIX}{i}"``.
WHEEL_PREFIX = "wheel_"
DEFAULT_WHEEL_MASS = 2.0
"""Each wheel's mass [kg]. A uniform thin disc of 2 kg with the issue's axial inertia
0.05 kg m² has the radius √(2 I / m) = 0.22 m: it fits in the paper's 0.5 m cube."""

G0 = 9.80665
"""Standard gravity [m/s²], the g0 of the specific impulse."""
HYDRAZINE_ISP = 220.0
"""Specific impulse [s] of a hydrazine monopropellant thruster (typical 220-230 s)."""
_UNIT_TOLERANCE = 1e-6
ALLOCATION_DAMPING = 1e-14
"""ε of the allocation's least squares |A f - w|² + ε |f|² [m² or 1]: A's singular values
are about 0.1-1 (lever arms of tenths of a metre), so the wrench moves by ~1e-13 of itself."""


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
    I_axial = check_number("inertia", inertia, minimum=0.0, inclusive=False)
    I_transverse = check_number(
        "transverse_inertia",
        I_axial / 2 if transverse_inertia is None else transverse_inertia,
        minimum=0.0,
        inclusive=False,
    )
    if I_axial > 2 * I_transverse:  # the triangle inequality I_axial <= 2 I_transverse
        raise ValueError(
            f"transverse_inertia = {I_transverse!r}; expected >= inertia / 2 = {I_axial / 2!r} "
            "(no rigid body has an axial moment above twice its transverse one)"
        )
    mass = check_number("mass", mass, minimum=0.0, inclusive=False)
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


def arm_joints(plant: MultibodyPlant) -> list[Joint]:
    """The driven joints that are not reaction wheels, in actuator order (every driven joint if
    the plant has no wheels)."""
    wheels = wheels_instance(plant)
    return [j for j in actuated_joints(plant) if j.model_instance() != wheels]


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

    With ``period`` 0 (the default) the speed limit switches the torque at |v_w| =
    ``max_speed``: an error-controlled integrator finds the switch (a step across it is
    rejected and shortened), so a wheel stops at ``max_speed`` to the integrator's accuracy —
    but a wheel held there makes the gate switch within every step, and the integrator crawls.
    With ``period`` > 0 the gate reads the speeds sampled every ``period`` (at t = 0 too) and
    held in between, as a wheel's drive electronics would: the torque changes only at the
    ticks, and a wheel may pass ``max_speed`` by what one period of torque adds
    (``max_torque`` · ``period`` / its inertia at most).
    """

    def __init__(
        self, *, num_wheels: int, max_torque: float, max_speed: float, period: float = 0.0
    ):
        super().__init__()
        if not (is_integer(num_wheels) and num_wheels > 0):
            raise ValueError(f"num_wheels = {num_wheels!r}; expected an integer > 0")
        self._n = int(num_wheels)
        self._max_torque = check_number("max_torque", max_torque, minimum=0.0, inclusive=False)
        self._max_speed = check_number("max_speed", max_speed, minimum=0.0, inclusive=False)
        period = check_number("period", period, minimum=0.0, inclusive=True, unit=" s")
        self._command = self.DeclareVectorInputPort("torque_command", num_wheels)
        self._state = self.DeclareVectorInputPort("wheel_state", 2 * num_wheels)
        self._held = None
        if period > 0:  # the speeds, sampled at the ticks
            self._held = self.DeclareDiscreteState(num_wheels)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
            self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self._torque = self.DeclareVectorOutputPort("torque", num_wheels, self._calc_torque)
        self._at_limit = self.DeclareVectorOutputPort("at_limit", num_wheels, self._calc_at_limit)

    def _sample(self, context, state) -> None:
        state.get_mutable_vector(self._held).SetFromVector(self._state.Eval(context)[self._n :])

    def _limited(self, context) -> tuple[np.ndarray, np.ndarray]:
        command = self._command.Eval(context)
        speed = (
            self._state.Eval(context)[self._n :]
            if self._held is None
            else context.get_discrete_state(self._held).get_value()
        )
        upper = np.where(speed >= self._max_speed, 0.0, self._max_torque)
        lower = np.where(speed <= -self._max_speed, 0.0, -self._max_torque)
        return command, np.clip(command, lower, upper)

    def _calc_torque(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._limited(context)[1])

    def _calc_at_limit(self, context, output: BasicVector) -> None:
        command, torque = self._limited(context)
        output.SetFromVector((torque != command).astype(float))


# --- Thrusters -------------------------------------------------------------------------------


def thrust_matrix(
    *, positions: Sequence[Sequence[float]], directions: Sequence[Sequence[float]]
) -> np.ndarray:
    """The 6 x n map A from the thrusters' forces f (n, each ≥ 0) to the wrench they apply to
    the base about its origin Bo, in the base frame B, in Drake's order [torque; force]: column
    i is [p_i × d_i; d_i] for thruster i at p_i (``positions``, B) pushing the base along the
    unit vector d_i (``directions``, B)."""
    p = np.asarray(positions, dtype=float) if _is_numeric(positions) else None
    d = _unit_vectors("directions", directions)
    if p is None or p.shape != d.shape or not np.all(np.isfinite(p)):
        raise ValueError(
            f"positions = {positions!r}; expected {len(d)} finite 3-vectors, one per direction"
        )
    return np.vstack([np.cross(p, d).T, d.T])


def wrench_deficiency(A: np.ndarray, rows: Sequence[int] | None = None) -> str | None:
    """None if the thrusters of ``A`` (:func:`thrust_matrix`) can produce every wrench with
    non-negative forces (their columns positively span R⁶), else one line saying why not.
    With ``rows`` (indices into [torque; force]): every wrench whose other rows are zero
    (the subspace a controller commands), instead of all of R⁶.

    The columns positively span R⁶ if and only if they have rank 6 and each column's negative
    is a non-negative combination of the columns (then the cone holds a whole basis and its
    negatives). A subspace: if and only if the cone holds +e_j and -e_j for each of its rows j
    (a convex cone that holds a basis and its negatives holds their span)."""
    if rows is not None:
        for j in rows:
            for sign in (1.0, -1.0):
                target = np.zeros(6)
                target[j] = sign
                if nnls(A, target)[1] > 1e-9:
                    kind, preposition = ("torque", "about") if j < 3 else ("force", "along")
                    return (
                        f"no non-negative forces make a pure {kind} {preposition} "
                        f"{'+' if sign > 0 else '-'}{'xyz'[j % 3]} (forces act one way only)"
                    )
        return None
    rank = np.linalg.matrix_rank(A)
    if rank < 6:
        return f"the thrusters span only {rank} of the 6 wrench directions (rank {rank} < 6)"
    for i, column in enumerate(A.T):
        _, residual = nnls(A, -column)
        if residual > 1e-9 * np.linalg.norm(column):
            return (
                f"the thrusters cannot produce the wrench -A[:, {i}] = "
                f"{np.round(-column, 6).tolist()} (the opposite of thruster {i}'s): forces "
                "act one way only"
            )
    return None


def allocate_thrust(
    wrench: Sequence[float],
    *,
    positions: Sequence[Sequence[float]],
    directions: Sequence[Sequence[float]],
    max_force: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The thrusters' forces f ∈ [0, ``max_force``]ⁿ [N] closest to the desired base
    ``wrench`` (6: [torque; force] about the base origin, in the base frame) in least squares,
    and the wrench A f they achieve (equal to ``wrench`` when it is reachable).

    Among many exact solutions (redundant thrusters) it returns the one of least Σf², not the
    fuel-optimal one: the least squares carry a tiny Tikhonov term (:data:`ALLOCATION_DAMPING`
    times |f|², which moves the wrench by about that times |w| relative), which makes the
    solution unique, so the forces change continuously with the wrench (an integrator that
    follows a thrust command does not meet jumps). Solved by SciPy's ``nnls`` (f ≥ 0); if a
    force then exceeds ``max_force`` (which :class:`Thrusters` would clip, so the wrench
    returned would not be the one applied), by the bounded ``lsq_linear`` (BVLS) instead."""
    A = thrust_matrix(positions=positions, directions=directions)
    w = np.asarray(wrench, dtype=float) if _is_numeric(wrench) else None
    if w is None or w.shape != (6,) or not np.all(np.isfinite(w)):
        raise ValueError(f"wrench = {wrench!r}; expected 6 finite numbers [torque; force]")
    f_max = check_number("max_force", max_force, minimum=0.0, inclusive=False)
    f = allocation_forces(damped_thrust_matrix(A), w, f_max)
    return f, A @ f


def damped_thrust_matrix(A: np.ndarray) -> np.ndarray:
    """[A; √ε I], the least squares of :func:`allocate_thrust` (ε: :data:`ALLOCATION_DAMPING`)."""
    return np.vstack([A, np.sqrt(ALLOCATION_DAMPING) * np.eye(A.shape[1])])


def allocation_forces(damped: np.ndarray, wrench: np.ndarray, max_force: float) -> np.ndarray:
    """:func:`allocate_thrust`'s forces from its :func:`damped_thrust_matrix` and checked
    arguments (a system that allocates at every tick builds the matrix once)."""
    target = np.r_[wrench, np.zeros(damped.shape[1])]
    f = nnls(damped, target)[0]
    if f.max(initial=0.0) > max_force:
        f = lsq_linear(damped, target, bounds=(0.0, max_force), method="bvls", tol=1e-14).x
    return np.clip(f, 0.0, max_force)  # exactly within the bounds


class Thrusters(Diagram):
    """Thrusters fixed to the base, as forces on it through the plant's applied spatial force
    input: Drake's ``Propeller`` (one per thruster, thrust along the +z of its frame P placed
    at the thruster with z along its force; no moment) behind a ``Saturation`` to
    [0, ``max_force``] (a thruster pushes one way only).

    .. pydrake_system::

        name: Thrusters
        input_ports:
        - thrust_command
        - body_poses
        output_ports:
        - spatial_forces
        - thrust

    ``thrust_command`` (n) is each thruster's commanded force [N]; ``thrust`` is the force
    applied (clipped). Connect ``body_poses`` from ``plant.get_body_poses_output_port()`` and
    ``spatial_forces`` to ``plant.get_applied_spatial_force_input_port()``. Thruster i sits at
    ``positions[i]`` and pushes the base along ``directions[i]`` (unit), both in the base frame.
    Inside (named): ``thrust_limit`` (Saturation), ``propellers`` (Propeller).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        *,
        positions: Sequence[Sequence[float]],
        directions: Sequence[Sequence[float]],
        max_force: float,
        base_body: str = BASE_BODY,
    ):
        super().__init__()
        check_plant(plant)
        A = thrust_matrix(positions=positions, directions=directions)
        f_max = check_number("max_force", max_force, minimum=0.0, inclusive=False)
        n = A.shape[1]
        if not plant.HasBodyNamed(base_body):
            raise ValueError(f"base_body = {base_body!r}; the plant has no body of that name")
        body = plant.GetBodyByName(base_body).index()
        infos = [
            PropellerInfo(body, RigidTransform(RotationMatrix.MakeFromOneVector(d, 2), p), 1.0, 0.0)
            for p, d in zip(np.asarray(positions, dtype=float), A[3:].T, strict=True)
        ]
        builder = DiagramBuilder()
        limit = builder.AddNamedSystem("thrust_limit", Saturation(np.zeros(n), np.full(n, f_max)))
        propellers = builder.AddNamedSystem("propellers", Propeller(infos))
        builder.Connect(limit.get_output_port(), propellers.get_command_input_port())
        builder.ExportInput(limit.get_input_port(), "thrust_command")
        builder.ExportInput(propellers.get_body_poses_input_port(), "body_poses")
        builder.ExportOutput(propellers.get_spatial_forces_output_port(), "spatial_forces")
        builder.ExportOutput(limit.get_output_port(), "thrust")
        builder.BuildInto(self)
        self.set_name("thrusters")


def propellant_mass(
    time: Sequence[float], thrust: np.ndarray, *, specific_impulse: float = HYDRAZINE_ISP
) -> float:
    """The propellant [kg] the logged ``thrust`` (k x n forces [N] at the k instants ``time``
    [s]) burns: ∫ Σ|F_i| dt / (Isp g0) (trapezoidal rule) at ``specific_impulse`` Isp [s]
    (default hydrazine monopropellant, 220 s)."""
    t = np.asarray(time, dtype=float)
    F = np.asarray(thrust, dtype=float)
    if t.ndim != 1 or len(t) < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError(f"time has shape {t.shape}; expected >= 2 increasing finite instants")
    if F.ndim == 1:
        F = F[:, None]
    if F.ndim != 2 or len(F) != len(t) or not np.all(np.isfinite(F)):
        raise ValueError(
            f"thrust has shape {F.shape}; expected {len(t)} rows (one per instant) of finite forces"
        )
    isp = check_number("specific_impulse", specific_impulse, minimum=0.0, inclusive=False)
    return float(np.trapezoid(np.abs(F).sum(axis=1), t) / (isp * G0))


def _paper_base_thrusters() -> dict:
    """12 thrusters on the faces of the paper's base, a 0.5 m cube centred on its centre of
    mass (``models/ffsat_3r.sdf``): for each axis k and sign s, two thrusters on the face
    -s e_k pushing the base along s e_k, 0.2 m to either side of the face's centre. A pair
    fired together is a pure force; fired crosswise (one of each opposed pair) a pure torque:
    x pairs torque about z, y pairs about x, z pairs about y."""
    h, r = 0.25, 0.2  # half the cube's edge, the thrusters' offset from a face's centre
    positions, directions = [], []
    for k in range(3):
        lever = (k + 1) % 3  # the axis along which the pair is offset
        for s in (1.0, -1.0):
            for side in (1.0, -1.0):
                p, d = np.zeros(3), np.zeros(3)
                p[k], p[lever], d[k] = -s * h, side * r, s
                positions.append(p.tolist())
                directions.append(d.tolist())
    return {"positions": positions, "directions": directions, "max_force": 2.0}


#: The shipped thruster set for the paper's base (:func:`_paper_base_thrusters`), the settings
#: of :class:`Thrusters` and :func:`allocate_thrust`: positions and directions in the base
#: frame [m], ``max_force`` 2 N each.
PAPER_BASE_THRUSTERS = _paper_base_thrusters()


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "add_reaction_wheels",
    "wheels_instance",
    "wheel_joints",
    "arm_joints",
    "WheelLimits",
    "Thrusters",
    "thrust_matrix",
    "wrench_deficiency",
    "allocate_thrust",
    "damped_thrust_matrix",
    "allocation_forces",
    "propellant_mass",
]
