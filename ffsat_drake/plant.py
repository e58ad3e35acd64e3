"""The free-floating robot plant: model loading (SDFormat or URDF), zero gravity, the checks a
model must pass, the robot's joints and end-effector frames, and the state helpers (Euler
angles, centre of mass, momentum) that every other module uses.

The paper's model lives in ``models/ffsat_3r.sdf`` only; nothing here re-types its Table 2.
Any other model qualifies when it has exactly one free body (the base) and every other joint is
an actuated revolute or prismatic joint (see :func:`check_robot`). A model's mass properties
can be changed in a context: a captured payload (:func:`attach_payload`) and the controller's
model errors (:func:`scale_mass_properties`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import (
    BodyIndex,
    Frame,
    FrameIndex,
    Joint,
    PrismaticJoint,
    RevoluteJoint,
    RigidBody,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.systems.framework import Context, DiagramBuilder

PACKAGE_NAME = "ffsat_drake"
MODEL_FILE_NAME = "ffsat_3r.sdf"
#: The paper's model's names (the defaults of a scenario's ``robot:`` entry).
BASE_BODY = "base"
JOINT_NAMES = ("joint1", "joint2", "joint3")
END_EFFECTOR_FRAME = "end_effector"
MODEL_SUFFIXES = (".sdf", ".urdf")


class ModelError(ValueError):
    """The model file is missing or malformed, or the robot in it does not fit: no such body,
    joint or frame, a base that is not free, a joint that is not actuated."""


def models_dir() -> Path:
    """The folder holding ``ffsat_3r.sdf`` and ``package.xml``.

    A wheel ships it inside the package (``ffsat_drake/models``); a checkout or editable install
    has it at the top of the repository.
    """
    here = Path(__file__).resolve().parent
    for candidate in (here / "models", here.parent / "models"):
        if (candidate / MODEL_FILE_NAME).is_file():
            return candidate
    raise ModelError(
        f"cannot find {MODEL_FILE_NAME} in {here / 'models'} or {here.parent / 'models'}"
    )


def default_model_file() -> Path:
    """The paper's model, ``models/ffsat_3r.sdf``."""
    return models_dir() / MODEL_FILE_NAME


def _load_model(
    plant: MultibodyPlant, model_file: str | Path | None, frames: Sequence[str]
) -> None:
    path = Path(model_file) if model_file else default_model_file()
    if not path.is_file():
        raise ModelError(f"model file {str(path)!r} does not exist (expected SDFormat or URDF)")
    if path.suffix.lower() not in MODEL_SUFFIXES:
        raise ModelError(
            f"model file {str(path)!r} has the suffix {path.suffix!r}; expected .sdf or .urdf"
        )
    parser = Parser(plant)
    parser.package_map().Add(PACKAGE_NAME, str(models_dir()))
    if (path.parent / "package.xml").is_file() and path.parent != models_dir():
        parser.package_map().AddPackageXml(str(path.parent / "package.xml"))
    try:
        parser.AddModels(file_name=str(path))
    except Exception as e:  # Drake reports parse errors as RuntimeError with the details.
        message = " ".join(str(e).split())
        raise ModelError(f"cannot parse model file {str(path)!r}: {message}") from None
    missing = [name for name in frames if not plant.HasFrameNamed(name)]
    if missing:
        raise ModelError(
            f"model file {str(path)!r} has no frame {', '.join(map(repr, missing))}; its frames: "
            + ", ".join(sorted({plant.get_frame(i).name() for i in _frame_indices(plant)}))
        )
    # Space: gravity is exactly zero (section 3.5).
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))


def _frame_indices(plant: MultibodyPlant):
    frames = (plant.get_frame(FrameIndex(i)) for i in range(plant.num_frames()))
    return [frame.index() for frame in frames if not frame.name().startswith("_")]


def add_satellite(
    builder: DiagramBuilder,
    *,
    time_step: float = 0.0,
    model_file: str | Path | None = None,
    base_body: str = BASE_BODY,
    frames: Sequence[str] = (END_EFFECTOR_FRAME,),
    before_finalize: Callable[[MultibodyPlant], object] | None = None,
    other_free_bodies: Sequence[str] = (),
):
    """Adds the finalised, checked robot plant (:func:`check_robot`) and a SceneGraph (so
    visualisers can attach) to ``builder``; returns ``(plant, scene_graph)``. ``time_step = 0``
    is continuous time. ``model_file`` None or "" is the paper's model. ``before_finalize``, if
    given, is called with the loaded plant before ``Finalize()`` to add to it (e.g.
    ``actuators.add_reaction_wheels``, or a free object to catch, ``target.add_target``, whose
    body is then named in ``other_free_bodies``: see :func:`check_robot`)."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    plant.set_name("plant")
    _load_model(plant, model_file, frames)
    if before_finalize is not None:
        before_finalize(plant)
    plant.Finalize()
    check_robot(
        plant, base_body=base_body, model_file=model_file, other_free_bodies=other_free_bodies
    )
    return plant, scene_graph


def make_satellite_plant(
    *,
    time_step: float = 0.0,
    model_file: str | Path | None = None,
    base_body: str = BASE_BODY,
    frames: Sequence[str] = (END_EFFECTOR_FRAME,),
    before_finalize: Callable[[MultibodyPlant], object] | None = None,
    other_free_bodies: Sequence[str] = (),
) -> MultibodyPlant:
    """A standalone finalised, checked robot plant (no SceneGraph), e.g. a controller's
    internal model; ``before_finalize`` and ``other_free_bodies`` as in :func:`add_satellite`."""
    plant = MultibodyPlant(time_step)
    _load_model(plant, model_file, frames)
    if before_finalize is not None:
        before_finalize(plant)
    plant.Finalize()
    check_robot(
        plant, base_body=base_body, model_file=model_file, other_free_bodies=other_free_bodies
    )
    return plant


def check_robot(
    plant: MultibodyPlant,
    *,
    base_body: str = BASE_BODY,
    model_file: str | Path | None = None,
    other_free_bodies: Sequence[str] = (),
) -> None:
    """ModelError unless the finalised ``plant`` is a free-floating robot: ``base_body`` is its
    one free body (Drake gave it a floating joint), and every other joint is an actuated
    revolute or prismatic joint (the joints the controller drives, in actuator order), or a
    weld. ``other_free_bodies`` names free bodies that are not the robot's (an object to catch,
    in its own model instance); they must be free bodies of the plant. The helpers that find
    the base (:func:`base_body_of` and those built on it) need the robot alone."""
    where = f"model file {str(model_file or default_model_file())!r}"
    if not plant.HasBodyNamed(base_body):
        bodies = sorted(body.name() for body in robot_bodies(plant))
        raise ModelError(f"{where} has no body {base_body!r} (base_body); its bodies: {bodies}")
    floating = sorted(plant.get_body(i).name() for i in plant.GetFloatingBaseBodies())
    for name in other_free_bodies:
        if name not in floating or name == base_body:
            raise ModelError(
                f"other_free_bodies names {name!r}, not a free body of the plant other than "
                f"the base {base_body!r}; free bodies: {floating}"
            )
    floating = [name for name in floating if name not in other_free_bodies]
    if not floating:
        raise ModelError(
            f"{where} has no free body: it is welded to the world (a fixed-base robot); a "
            "free-floating robot's base must have no joint to the world"
        )
    if floating != [base_body]:
        raise ModelError(
            f"{where}: base_body = {base_body!r} is not the model's one free body; free bodies: "
            f"{floating} (give base_body the free one; every other body must hang from it)"
        )
    actuated = {
        plant.get_joint_actuator(i).joint().index() for i in plant.GetJointActuatorIndices()
    }
    for i in plant.GetJointIndices():
        joint = plant.get_joint(i)
        if joint.num_velocities() == 0 or joint.child_body().is_floating_base_body():
            continue  # a weld, or the base's own floating joint
        if not isinstance(joint, (RevoluteJoint, PrismaticJoint)):
            raise ModelError(
                f"{where}: joint {joint.name()!r} is a {joint.type_name()} joint; only revolute "
                "and prismatic joints (and welds) are supported"
            )
        if joint.index() not in actuated:
            raise ModelError(
                f"{where}: joint {joint.name()!r} has no actuator; every joint must be actuated "
                "(in URDF, add a <transmission> for it)"
            )
    if plant.num_actuators() == 0:
        raise ModelError(f"{where} has no actuated joint")


def check_plant(plant) -> MultibodyPlant:
    """``plant`` if it is a finalised MultibodyPlant; ValueError otherwise (the systems built on
    a plant check their argument with this)."""
    if not isinstance(plant, MultibodyPlant):
        raise ValueError(f"plant = {plant!r}; expected a MultibodyPlant")
    if not plant.is_finalized():
        raise ValueError("plant is not finalised; call plant.Finalize() first")
    return plant


def robot_bodies(plant: MultibodyPlant) -> list[RigidBody]:
    """Every body of the plant but the world."""
    return [plant.get_body(BodyIndex(i)) for i in range(1, plant.num_bodies())]


def base_body_of(plant: MultibodyPlant) -> RigidBody:
    """The robot's free-floating base: the plant's one floating body or, when the plant also
    holds other free bodies (``other_free_bodies``: an object in its own model instance), the
    one in a model instance of the robot's actuated joints."""
    floating = [plant.get_body(i) for i in sorted(plant.GetFloatingBaseBodies())]
    if len(floating) > 1:
        robot = {joint.model_instance() for joint in actuated_joints(plant)}
        floating = [body for body in floating if body.model_instance() in robot]
    if len(floating) != 1:  # check_robot made sure there is one
        raise ModelError(f"cannot tell the robot's base among the free bodies {floating}")
    return floating[0]


def actuated_joints(plant: MultibodyPlant) -> list[Joint]:
    """The driven joints, in actuator order (the order of u, and of the joints in q_r)."""
    return [plant.get_joint_actuator(i).joint() for i in plant.GetJointActuatorIndices()]


def joint_names(plant: MultibodyPlant) -> list[str]:
    """The driven joints' names, in actuator order."""
    return [joint.name() for joint in actuated_joints(plant)]


def set_default_joint_positions(plant: MultibodyPlant, positions: Mapping[str, float]) -> None:
    """Makes ``positions`` (joint name -> angle [rad] or displacement [m]) the plant's default
    joint positions; joints not named keep 0 (the model's zero). Every new context starts from
    them, and so does seeding, which resets the state to the defaults. ModelError for a name
    that is not a driven joint of the plant."""
    names = joint_names(plant)
    unknown = [name for name in positions if name not in names]
    if unknown:
        raise ModelError(
            f"initial_joint_positions names {', '.join(map(repr, unknown))}, not a joint of the "
            f"model; its joints: {names}"
        )
    for joint in actuated_joints(plant):
        joint.set_default_positions([float(positions.get(joint.name(), 0.0))])


def end_effector_frame(plant: MultibodyPlant, name: str = END_EFFECTOR_FRAME) -> Frame:
    """The frame ``name`` (default: the paper's E at the tip of link 3, eq. 5)."""
    return plant.GetFrameByName(name)


def joint_position_indices(plant: MultibodyPlant) -> np.ndarray:
    """Indices of the driven joints' positions q_r in the plant's position vector."""
    return np.array([joint.position_start() for joint in actuated_joints(plant)])


def joint_velocity_indices(plant: MultibodyPlant) -> np.ndarray:
    """Indices of the driven joints' rates q̇_r in the plant's velocity vector."""
    return np.array([joint.velocity_start() for joint in actuated_joints(plant)])


def joint_state_indices(plant: MultibodyPlant) -> np.ndarray:
    """Indices of (q_r, q̇_r) in the plant's state vector x = [q; v]: n positions, then n
    velocities."""
    return np.concatenate(
        [joint_position_indices(plant), plant.num_positions() + joint_velocity_indices(plant)]
    )


def base_velocity_indices(plant: MultibodyPlant) -> np.ndarray:
    """Indices of the base's (ω_WB, v_WB) in the velocity vector (6; both in world)."""
    start = base_body_of(plant).floating_velocities_start_in_v()
    return np.arange(start, start + 6)


def euler_xyz(R: RotationMatrix | np.ndarray) -> np.ndarray:
    """The paper's Euler angles (α, β, γ) with R = Rot(X, α)·Rot(Y, β)·Rot(Z, γ) (eq. 1).

    Principal ranges: α, γ ∈ (−π, π], β ∈ [−π/2, π/2]; the paper's stated ranges (section 2)
    do not fit an XYZ sequence. Singular (gimbal lock) at β = ±π/2.
    """
    R = R.matrix() if isinstance(R, RotationMatrix) else np.asarray(R)
    beta = np.arcsin(np.clip(R[0, 2], -1.0, 1.0))
    alpha = np.arctan2(-R[1, 2], R[2, 2])
    gamma = np.arctan2(-R[0, 1], R[0, 0])
    return np.array([alpha, beta, gamma])


def base_euler_xyz(plant: MultibodyPlant, context: Context) -> np.ndarray:
    """The base orientation R_WB as the paper's XYZ Euler angles."""
    X_WB = plant.EvalBodyPoseInWorld(context, base_body_of(plant))
    return euler_xyz(X_WB.rotation())


def com_and_momentum(plant: MultibodyPlant, context: Context) -> tuple[np.ndarray, np.ndarray]:
    """The system centre of mass p_WScm and the spatial momentum about it, expressed in world,
    as a 6-vector (rotational, translational). Both are constant in free flight (eq. 27)."""
    p_WScm = plant.CalcCenterOfMassPositionInWorld(context)
    L_WScm_W = plant.CalcSpatialMomentumInWorldAboutPoint(context, p_WScm)
    return p_WScm, np.concatenate([L_WScm_W.rotational(), L_WScm_W.translational()])


def new_model_context(plant: MultibodyPlant, model: Context | None = None) -> Context:
    """A new context of ``plant`` with the mass properties of ``model`` (a context of the same
    plant: a controller's model of the robot), or the plant's own if None."""
    return plant.CreateDefaultContext() if model is None else model.Clone()


# Mass properties are context parameters in Drake: seeding (``noise.seed_context``, which calls
# SetRandomContext) resets them to the model's, so these are applied after it.


def scale_mass_properties(
    plant: MultibodyPlant,
    context: Context,
    *,
    base_mass: float = 0.0,
    base_inertia: float = 0.0,
    link_mass: float = 0.0,
    link_inertia: float = 0.0,
) -> None:
    """Writes into ``context`` a model with relative mass-property errors: each body's mass is
    (1 + ``*_mass``) times the model's and its rotational inertia about its centre of mass
    (1 + ``*_inertia``) times the model's, the centre of mass where it is; ``base_*`` for the
    base, ``link_*`` for every other body. Each error > -1 (ValueError otherwise)."""
    errors = {
        "base_mass": base_mass,
        "base_inertia": base_inertia,
        "link_mass": link_mass,
        "link_inertia": link_inertia,
    }
    for name, value in errors.items():
        if not (np.isfinite(value) and value > -1):
            raise ValueError(f"{name} = {value!r}; expected a relative error > -1")
    base = base_body_of(plant)
    for body in robot_bodies(plant):
        mass_error, inertia_error = (
            (base_mass, base_inertia) if body.index() == base.index() else (link_mass, link_inertia)
        )
        M_BBo_B = body.default_spatial_inertia()
        p_BoBcm_B = M_BBo_B.get_com()
        I_BBcm_B = M_BBo_B.Shift(p_BoBcm_B).CalcRotationalInertia()
        body.SetSpatialInertiaInBodyFrame(
            context,
            SpatialInertia.MakeFromCentralInertia(
                M_BBo_B.get_mass() * (1.0 + mass_error), p_BoBcm_B, I_BBcm_B * (1.0 + inertia_error)
            ),
        )


def attach_payload(
    plant: MultibodyPlant,
    context: Context,
    *,
    frame: str,
    mass: float,
    inertia: Sequence[float],
    offset: Sequence[float],
) -> None:
    """Adds a payload rigidly held at ``frame`` F to the body B of that frame, in ``context``: B
    becomes the composite of itself and a body of ``mass`` [kg] with its centre of mass at
    p_FPcm = ``offset`` [m] and principal moments ``inertia`` [kg m²] about it along F's axes.
    A weld adds no degree of freedom, so the composite is the same dynamics as a welded body."""
    M_PFo_F = SpatialInertia.MakeFromCentralInertia(
        float(mass), np.asarray(offset, dtype=float), RotationalInertia(*map(float, inertia))
    )
    body = plant.GetFrameByName(frame).body()
    M_BBo_B = body.CalcSpatialInertiaInBodyFrame(context)
    M_BBo_B += in_body_frame(plant, frame, M_PFo_F)
    body.SetSpatialInertiaInBodyFrame(context, M_BBo_B)


def in_body_frame(plant: MultibodyPlant, frame: str, M_PFo_F: SpatialInertia) -> SpatialInertia:
    """A body P's spatial inertia about the origin of ``frame`` F, expressed in F, as M_PBo_B:
    about the origin of F's body B, expressed in B (to add to B's own)."""
    X_BF = plant.GetFrameByName(frame).GetFixedPoseInBodyFrame()
    return M_PFo_F.ReExpress(X_BF.rotation()).Shift(-X_BF.translation())
