"""The free-floating satellite plant: model loading, zero gravity, names, and the state helpers
(Euler angles, centre of mass, momentum) that every other module uses.

The model lives in ``models/ffsat_3r.sdf`` only; nothing here re-types the paper's Table 2.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import Context, DiagramBuilder

PACKAGE_NAME = "ffsat_drake"
MODEL_FILE_NAME = "ffsat_3r.sdf"
BASE_BODY = "base"
LINK_BODIES = ("link1", "link2", "link3")
JOINT_NAMES = ("joint1", "joint2", "joint3")
END_EFFECTOR_FRAME = "end_effector"


class ModelError(ValueError):
    """The model file is missing, malformed, or lacks a body, joint or frame we rely on."""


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


def _load_model(plant: MultibodyPlant, model_file: str | Path | None) -> None:
    path = Path(model_file) if model_file is not None else default_model_file()
    if not path.is_file():
        raise ModelError(f"model file {str(path)!r} does not exist (expected an SDFormat file)")
    parser = Parser(plant)
    parser.package_map().Add(PACKAGE_NAME, str(models_dir()))
    try:
        parser.AddModels(file_name=str(path))
    except Exception as e:  # Drake reports parse errors as RuntimeError with the details.
        raise ModelError(f"cannot parse model file {str(path)!r}: {e}") from None
    missing = [name for name in (BASE_BODY, *LINK_BODIES) if not plant.HasBodyNamed(name)]
    missing += [name for name in JOINT_NAMES if not plant.HasJointNamed(name)]
    missing += [] if plant.HasFrameNamed(END_EFFECTOR_FRAME) else [END_EFFECTOR_FRAME]
    if missing:
        raise ModelError(f"model file {str(path)!r} lacks {', '.join(missing)}")
    actuated = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()]
    if actuated != list(JOINT_NAMES):
        raise ModelError(
            f"model file {str(path)!r} actuates {actuated}; expected one actuator per joint, "
            f"in the order {list(JOINT_NAMES)}"
        )
    # Space: gravity is exactly zero (section 3.5).
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))


def add_satellite(
    builder: DiagramBuilder, *, time_step: float = 0.0, model_file: str | Path | None = None
):
    """Adds the finalised satellite plant and a SceneGraph (so visualisers can attach) to
    ``builder``; returns ``(plant, scene_graph)``. ``time_step = 0`` is continuous time."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    plant.set_name("plant")
    _load_model(plant, model_file)
    plant.Finalize()
    return plant, scene_graph


def make_satellite_plant(
    *, time_step: float = 0.0, model_file: str | Path | None = None
) -> MultibodyPlant:
    """A standalone finalised satellite plant (no SceneGraph), e.g. a controller's internal
    model."""
    plant = MultibodyPlant(time_step)
    _load_model(plant, model_file)
    plant.Finalize()
    return plant


def check_plant(plant) -> MultibodyPlant:
    """``plant`` if it is a finalised MultibodyPlant; ValueError otherwise (the systems built on
    a plant check their argument with this)."""
    if not isinstance(plant, MultibodyPlant):
        raise ValueError(f"plant = {plant!r}; expected a MultibodyPlant")
    if not plant.is_finalized():
        raise ValueError("plant is not finalised; call plant.Finalize() first")
    return plant


def set_default_joint_angles(plant: MultibodyPlant, angles) -> None:
    """Makes ``angles`` (q1, q2, q3) [rad] the plant's default joint angles: every new context
    starts from them, and so does seeding, which resets the state to the defaults."""
    for name, angle in zip(JOINT_NAMES, angles, strict=True):
        plant.GetJointByName(name).set_default_angle(angle)


def end_effector_frame(plant: MultibodyPlant) -> Frame:
    """The frame E at the tip of link 3 (eq. 5)."""
    return plant.GetFrameByName(END_EFFECTOR_FRAME)


def joint_position_indices(plant: MultibodyPlant) -> np.ndarray:
    """Indices of q1, q2, q3 in the plant's position vector."""
    return np.array([plant.GetJointByName(n).position_start() for n in JOINT_NAMES])


def joint_velocity_indices(plant: MultibodyPlant) -> np.ndarray:
    """Indices of q̇1, q̇2, q̇3 in the plant's velocity vector."""
    return np.array([plant.GetJointByName(n).velocity_start() for n in JOINT_NAMES])


def joint_state_indices(plant: MultibodyPlant) -> np.ndarray:
    """Indices of (q_r, q̇_r) in the plant's state vector x = [q; v]: three positions, then
    three velocities."""
    return np.concatenate(
        [joint_position_indices(plant), plant.num_positions() + joint_velocity_indices(plant)]
    )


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
    X_WB = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(BASE_BODY))
    return euler_xyz(X_WB.rotation())


def com_and_momentum(plant: MultibodyPlant, context: Context) -> tuple[np.ndarray, np.ndarray]:
    """The system centre of mass p_WScm and the spatial momentum about it, expressed in world,
    as a 6-vector (rotational, translational). Both are constant in free flight (eq. 27)."""
    p_WScm = plant.CalcCenterOfMassPositionInWorld(context)
    L_WScm_W = plant.CalcSpatialMomentumInWorldAboutPoint(context, p_WScm)
    return p_WScm, np.concatenate([L_WScm_W.rotational(), L_WScm_W.translational()])
