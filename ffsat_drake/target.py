"""The tumbling object to catch: its model in a plant and its initial motion, the prediction of
its grapple frame's motion as a torque-free rigid body, and its measurement (truth plus seeded
noise).

The shipped object is ``models/target_box.sdf``: one free body ``target`` (a 20 kg box with
three different principal moments) with a handle and the grapple frame ``handle`` (the file
states its mass properties and frames). Its settings are the issue's ``target: {model_file,
body, grapple_frame, position, rpy, velocity, angular_velocity}``: the first three go to
:func:`add_target`, the others to :func:`set_target_state`.

In free flight nothing acts on the object, so its centre of mass moves on a straight line and
its rotation obeys Euler's equations, I ω̇_B + ω_B × I ω_B = 0 (body frame, about the centre of
mass). :func:`predict_grapple` integrates them (scipy's DOP853, relative tolerance 1e-13) from
one measured pose and twist; :class:`TargetPredictor` does it in a diagram, once per
measurement latched every ``period`` (:class:`GrappleTrajectory`, read at each tick from the
integration's dense output).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialAcceleration, SpatialVelocity
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer
from scipy.integrate import solve_ivp

from ffsat_drake.noise import RandomNoise
from ffsat_drake.plant import PACKAGE_NAME, check_plant, models_dir
from ffsat_drake.util import check_number, is_finite

TARGET_MODEL_FILE_NAME = "target_box.sdf"
TARGET_BODY = "target"
GRAPPLE_FRAME = "handle"
#: A free body's state in the plant's state output of its model instance: quaternion
#: (w, x, y, z) of R_WT, p_WT, ω_WT, v_WT (both in world, v of T's origin).
STATE_SIZE = 13
_RTOL = 1e-13
_ATOL = 1e-15
#: :class:`TargetPredictor` integrates each latch over its period times (1 + this): the next
#: latch's time, t0 + period, may exceed it by a rounding.
HORIZON_MARGIN = 1e-6


def default_target_file() -> Path:
    """The shipped object, ``models/target_box.sdf``."""
    return models_dir() / TARGET_MODEL_FILE_NAME


def add_target(
    plant: MultibodyPlant,
    *,
    model_file: str | Path | None = None,
    body: str = TARGET_BODY,
    grapple_frame: str = GRAPPLE_FRAME,
) -> ModelInstanceIndex:
    """Adds the object of ``model_file`` (default the shipped box) to the not-yet-finalised
    ``plant`` as its own model instance, which it returns. ValueError if the file does not
    parse, or has no body ``body`` or frame ``grapple_frame`` on it. ``body`` must have no
    joint: Drake makes it a free body at ``Finalize()`` (name it in ``plant.add_satellite``'s
    ``other_free_bodies``)."""
    if plant.is_finalized():
        raise ValueError("plant is finalised; add the target before plant.Finalize()")
    path = Path(model_file) if model_file else default_target_file()
    parser = Parser(plant)
    parser.package_map().Add(PACKAGE_NAME, str(models_dir()))
    try:
        (instance,) = parser.AddModels(file_name=str(path))
    except Exception as e:  # Drake reports parse errors as RuntimeError with the details.
        message = " ".join(str(e).split())
        raise ValueError(f"cannot load target model_file {str(path)!r}: {message}") from None
    for kind, name, exists in (
        ("body", body, plant.HasBodyNamed(body, instance)),
        ("grapple_frame", grapple_frame, plant.HasFrameNamed(grapple_frame, instance)),
    ):
        if not exists:
            raise ValueError(f"target model_file {str(path)!r} has no {kind} {name!r}")
    if plant.GetFrameByName(grapple_frame, instance).body().name() != body:
        raise ValueError(f"grapple_frame {grapple_frame!r} is not attached to body {body!r}")
    return instance


def _vector3(name: str, value) -> np.ndarray:
    array = np.asarray(value, dtype=float) if isinstance(value, Sequence | np.ndarray) else None
    if array is None or array.shape != (3,) or not all(map(is_finite, array)):
        raise ValueError(f"{name} = {value!r}; expected three finite numbers")
    return array


def set_target_state(
    plant: MultibodyPlant,
    context: Context,
    *,
    body: str = TARGET_BODY,
    position: Sequence[float] = (0.0, 0.0, 0.0),
    rpy: Sequence[float] = (0.0, 0.0, 0.0),
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
    angular_velocity: Sequence[float] = (0.0, 0.0, 0.0),
) -> None:
    """Sets the free body ``body``'s pose X_WT (``position`` [m] of its origin, roll-pitch-yaw
    ``rpy`` [rad]) and twist V_WT (``velocity`` [m/s] of its origin, ``angular_velocity``
    [rad/s], both in world) in the plant ``context``."""
    target = plant.GetBodyByName(body)
    X_WT = RigidTransform(RollPitchYaw(_vector3("rpy", rpy)), _vector3("position", position))
    V_WT = SpatialVelocity(
        _vector3("angular_velocity", angular_velocity), _vector3("velocity", velocity)
    )
    plant.SetFreeBodyPose(context, target, X_WT)
    plant.SetFreeBodySpatialVelocity(context, target, V_WT)


@dataclass(frozen=True, kw_only=True)
class RigidBodyModel:
    """What the prediction needs of the object: its mass properties and the grapple frame G.

    ``I_Tcm_T`` is the rotational inertia about the centre of mass in the body frame T (3 × 3),
    ``p_TTcm`` the centre of mass in T, ``X_TG`` the grapple frame's pose in T."""

    I_Tcm_T: np.ndarray
    p_TTcm: np.ndarray
    X_TG: RigidTransform

    @classmethod
    def from_plant(
        cls, plant: MultibodyPlant, *, body: str = TARGET_BODY, grapple_frame: str = GRAPPLE_FRAME
    ) -> RigidBodyModel:
        """The model's mass properties and frame as written in ``plant`` (finalised)."""
        check_plant(plant)
        target = plant.GetBodyByName(body)
        M_TTo_T = target.default_spatial_inertia()
        p_TTcm = M_TTo_T.get_com()
        I_Tcm_T = M_TTo_T.Shift(p_TTcm).CalcRotationalInertia().CopyToFullMatrix3()
        frame = plant.GetFrameByName(grapple_frame, target.model_instance())
        return cls(
            I_Tcm_T=I_Tcm_T,
            p_TTcm=p_TTcm,
            X_TG=frame.CalcPoseInBodyFrame(plant.CreateDefaultContext()),
        )


@dataclass(frozen=True)
class GrappleMotion:
    """The grapple frame G's predicted pose X_WG, twist V_WG and spatial acceleration A_WG (of
    G's origin, in world) at one time."""

    X_WG: RigidTransform
    V_WG: SpatialVelocity
    A_WG: SpatialAcceleration


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 3-vectors (numpy's ``cross`` costs ten times more on one pair)."""
    return np.array([
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ])  # fmt: skip


class GrappleTrajectory:
    """The grapple frame's motion over [0, ``horizon``] seconds after one measurement of a
    torque-free rigid body: one DOP853 integration (rtol 1e-13, atol 1e-15) with its dense
    output, read at any time in that span (:meth:`motions`). :func:`predict_grapple` makes one
    per call; :class:`TargetPredictor` one per latch, over its period, so that a control tick
    reads a polynomial instead of integrating again.

    The centre of mass keeps its velocity; ω_B follows Euler's equations and R_WT' = R_WT [ω_B]×,
    integrated together. Then, with r = R_WT (p_TG - p_TTcm): ω_W = R_WT ω_B, α_W = R_WT ω̇_B,
    v_WG = v_WTcm + ω_W × r and a_WG = α_W × r + ω_W × (ω_W × r).
    """

    def __init__(
        self, model: RigidBodyModel, X_WT: RigidTransform, V_WT: SpatialVelocity, horizon: float
    ):
        if not (is_finite(horizon) and horizon >= 0):
            raise ValueError(f"horizon = {horizon!r}; expected a finite time >= 0 [s]")
        self._model, self.horizon = model, float(horizon)
        self._I_inv = np.linalg.inv(model.I_Tcm_T)
        R0 = X_WT.rotation().matrix()
        self._p_WTcm0 = X_WT @ model.p_TTcm
        self._v_WTcm = V_WT.translational() + _cross(
            V_WT.rotational(), self._p_WTcm0 - X_WT.translation()
        )
        self._p_TcmG_T = model.X_TG.translation() - model.p_TTcm
        self._y0 = np.concatenate([R0.ravel(), R0.T @ V_WT.rotational()])
        self._solution = None
        if self.horizon > 0:
            solution = solve_ivp(self._rhs, (0.0, self.horizon), self._y0, method="DOP853",
                                 dense_output=True, rtol=_RTOL, atol=_ATOL)  # fmt: skip
            if not solution.success:
                raise RuntimeError(f"predict_grapple: the integration failed: {solution.message}")
            self._solution = solution.sol

    def _w_dot(self, w_B: np.ndarray) -> np.ndarray:
        return -self._I_inv @ _cross(w_B, self._model.I_Tcm_T @ w_B)

    def _rhs(self, _t: float, y: np.ndarray) -> np.ndarray:
        R, w_B = y[:9].reshape(3, 3), y[9:]
        w_hat = np.array([[0, -w_B[2], w_B[1]], [w_B[2], 0, -w_B[0]], [-w_B[1], w_B[0], 0]])
        return np.concatenate([(R @ w_hat).ravel(), self._w_dot(w_B)])

    def motions(self, times: Sequence[float]) -> list[GrappleMotion]:
        """The motion at ``times`` (seconds after the measurement, each in [0, horizon])."""
        times = np.asarray(times, dtype=float)
        if (
            times.ndim != 1
            or not np.all(np.isfinite(times))
            or np.any(times < 0)
            or np.any(times > self.horizon)
        ):
            raise ValueError(f"times = {times!r}; expected finite times in [0, {self.horizon}] s")
        states = np.repeat(self._y0[:, None], len(times), axis=1)
        if self._solution is not None and len(times) == 1:  # a tick's: scipy's scalar path
            states = self._solution(float(times[0]))[:, None]
        elif self._solution is not None:
            states = self._solution(times)
        motions = []
        for t, y in zip(times, states.T, strict=True):
            R, w_B = y[:9].reshape(3, 3), y[9:]
            R_WT = RotationMatrix.ProjectToRotationMatrix(R)  # orthonormal to the 1e-13
            w_W, alpha_W = R @ w_B, R @ self._w_dot(w_B)
            r = R @ self._p_TcmG_T
            p_WG = self._p_WTcm0 + self._v_WTcm * t + r
            X_WG = RigidTransform(R_WT, p_WG) @ RigidTransform(self._model.X_TG.rotation())
            V_WG = SpatialVelocity(w_W, self._v_WTcm + _cross(w_W, r))
            A_WG = SpatialAcceleration(alpha_W, _cross(alpha_W, r) + _cross(w_W, _cross(w_W, r)))
            motions.append(GrappleMotion(X_WG, V_WG, A_WG))
        return motions


def predict_grapple(
    model: RigidBodyModel, X_WT: RigidTransform, V_WT: SpatialVelocity, times: Sequence[float]
) -> list[GrappleMotion]:
    """The grapple frame's motion at ``times`` (seconds after the measurement, each >= 0) of a
    torque-free rigid body whose frame T had the pose ``X_WT`` and twist ``V_WT`` (of T's
    origin, in world) at the measurement: one :class:`GrappleTrajectory` integrated up to the
    latest of ``times``, read at each."""
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or not np.all(np.isfinite(times)) or np.any(times < 0):
        raise ValueError(f"times = {times!r}; expected finite times >= 0 [s]")
    return GrappleTrajectory(model, X_WT, V_WT, float(times.max(initial=0.0))).motions(times)


def pose_and_twist_from_state(x: Sequence[float]) -> tuple[RigidTransform, SpatialVelocity]:
    """X_WT and V_WT from a free body's 13-vector state (:data:`STATE_SIZE`); the quaternion
    is normalised (a measured one need not be a unit quaternion). ValueError for a zero one."""
    x = np.asarray(x, dtype=float)
    norm = np.linalg.norm(x[:4]) if x.shape == (STATE_SIZE,) else 0.0
    if norm == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"target state = {x!r}; expected 13 finite numbers, quaternion not 0")
    X_WT = RigidTransform(Quaternion(x[:4] / norm), x[4:7])
    return X_WT, SpatialVelocity(x[7:10], x[10:13])


class TargetPredictor(LeafSystem):
    """The grapple frame's motion predicted from the latest measurement of the object.

    .. pydrake_system::

        name: TargetPredictor
        input_ports:
        - measured_state
        output_ports:
        - grapple_pose
        - grapple_twist
        - grapple_acceleration

    ``measured_state`` is the object's 13-vector state (:data:`STATE_SIZE`; the plant's state
    output of the target's model instance, or a noisy one from :func:`make_target_sensor`). At
    t = 0 and every ``period`` after, the system latches it and its time t0 (discrete state);
    at time t the outputs (a RigidTransform X_WG, a SpatialVelocity V_WG and a
    SpatialAcceleration A_WG, all in world, of G's origin) are the torque-free motion from the
    latched measurement over t - t0: the reference a pose task tracks between measurements.
    One integration per latch (a cache entry that depends on the latched state only: a
    :class:`GrappleTrajectory` over the ``period``, with :data:`HORIZON_MARGIN`) serves every
    evaluation until the next latch, read from its dense output; the three outputs share one
    reading per time (a second cache entry). Before the first latch (a context not yet
    initialized, or another system's initialization event reading it, such as a sampled
    controller's first tick) the outputs are the measurement's own. A time past the horizon (a
    latch missed: only if the system is driven by hand) integrates again from the latch
    (:func:`predict_grapple`).
    """

    def __init__(self, *, model: RigidBodyModel, period: float):
        LeafSystem.__init__(self)
        if not (is_finite(period) and period > 0):
            raise ValueError(f"period = {period!r}; expected a finite number > 0 [s]")
        self._model = model
        self._measured_state = self.DeclareVectorInputPort("measured_state", STATE_SIZE)
        # [t0, x(t0)]; t0 NaN until the first latch, when the outputs are the measurement's own
        # (initialization events run together: another system's initialization, a sampled
        # controller's first tick, reads this one's outputs before its latch).
        initial = np.zeros(1 + STATE_SIZE)
        initial[0], initial[1] = np.nan, 1.0
        self._latched = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._latch)
        self.DeclareInitializationDiscreteUpdateEvent(self._latch)
        self._horizon = period * (1 + HORIZON_MARGIN)
        # One integration per latch; one reading of it per time, shared by the three outputs.
        self._trajectory = self.DeclareCacheEntry(
            "the grapple frame's motion over the period after the latch",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(None),
                calc=lambda context, value: value.set_value(self._integrate(context)),
            ),
            {self.discrete_state_ticket(self._latched)},
        )
        self._prediction = self.DeclareCacheEntry(
            "the grapple frame's predicted motion",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(None),
                calc=lambda context, value: value.set_value(self._predict(context)),
            ),
            {self.time_ticket(), self._trajectory.ticket(), self._measured_state.ticket()},
        )
        for name, value, field in (
            ("grapple_pose", RigidTransform(), "X_WG"),
            ("grapple_twist", SpatialVelocity(), "V_WG"),
            ("grapple_acceleration", SpatialAcceleration(), "A_WG"),
        ):
            self.DeclareAbstractOutputPort(
                name,
                lambda value=value: AbstractValue.Make(value),
                lambda context, output, field=field: output.set_value(
                    getattr(self._prediction.Eval(context), field)
                ),
                prerequisites_of_calc={self._prediction.ticket()},
            )

    def _latch(self, context: Context, discrete_state) -> None:
        x = self._measured_state.Eval(context)
        discrete_state.set_value(self._latched, np.concatenate([[context.get_time()], x]))

    def _integrate(self, context: Context) -> GrappleTrajectory:
        X_WT, V_WT = pose_and_twist_from_state(
            context.get_discrete_state(self._latched).value()[1:]
        )
        return GrappleTrajectory(self._model, X_WT, V_WT, self._horizon)

    def _predict(self, context: Context) -> GrappleMotion:
        t0 = context.get_discrete_state(self._latched).value()[0]
        if np.isnan(t0):  # not latched yet: the measurement now
            X_WT, V_WT = pose_and_twist_from_state(self._measured_state.Eval(context))
            return predict_grapple(self._model, X_WT, V_WT, [0.0])[0]
        tau = max(context.get_time() - t0, 0.0)
        trajectory = self._trajectory.Eval(context)
        if tau > trajectory.horizon:
            X_WT, V_WT = pose_and_twist_from_state(
                context.get_discrete_state(self._latched).value()[1:]
            )
            return predict_grapple(self._model, X_WT, V_WT, [tau])[0]
        return trajectory.motions([tau])[0]


class GrappleReference(LeafSystem):
    """The grapple frame's predicted motion (:class:`TargetPredictor`'s outputs) as a position
    task's desired trajectory: (p_WG, v_WG, a_WG), 9 values in world [m, m/s, m/s²], the form
    of ``trajectory.CircleTrajectorySource``'s output, so the end effector follows the grapple
    frame's origin.

    .. pydrake_system::

        name: GrappleReference
        input_ports:
        - grapple_pose
        - grapple_twist
        - grapple_acceleration
        output_ports:
        - desired_trajectory
    """

    def __init__(self):
        LeafSystem.__init__(self)
        self._pose = self.DeclareAbstractInputPort(
            "grapple_pose", AbstractValue.Make(RigidTransform())
        )
        self._twist = self.DeclareAbstractInputPort(
            "grapple_twist", AbstractValue.Make(SpatialVelocity())
        )
        self._acceleration = self.DeclareAbstractInputPort(
            "grapple_acceleration", AbstractValue.Make(SpatialAcceleration())
        )
        self.DeclareVectorOutputPort("desired_trajectory", 9, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(
            np.concatenate([
                self._pose.Eval(context).translation(),
                self._twist.Eval(context).translational(),
                self._acceleration.Eval(context).translational(),
            ])
        )  # fmt: skip


#: Stated default measurement noise (a vision-based pose tracker at 10 Hz): standard deviations.
DEFAULT_POSITION_NOISE = 1e-3
"""σ of each coordinate of p_WT [m]."""
DEFAULT_ATTITUDE_NOISE = 1e-3
"""σ of each component of the attitude error's rotation vector [rad]."""
DEFAULT_ANGULAR_VELOCITY_NOISE = 5e-4
"""σ of each component of ω_WT [rad/s]."""
DEFAULT_VELOCITY_NOISE = 1e-3
"""σ of each component of v_WT [m/s]."""
DEFAULT_SENSOR_PERIOD = 0.1
"""Time between measurements [s]."""


def make_target_sensor(
    *,
    position_noise: float = DEFAULT_POSITION_NOISE,
    attitude_noise: float = DEFAULT_ATTITUDE_NOISE,
    angular_velocity_noise: float = DEFAULT_ANGULAR_VELOCITY_NOISE,
    velocity_noise: float = DEFAULT_VELOCITY_NOISE,
    sample_period: float = DEFAULT_SENSOR_PERIOD,
    name: str = "target_sensor",
) -> RandomNoise:
    """The object's measured state: its true 13-vector state (``signal``) plus Gaussian noise
    (``noisy_signal``, ``noise`` = measured minus true), drawn every ``sample_period`` and held
    (``noise.RandomNoise``; seed it with ``noise.seed_context``).

    Each quaternion component gets σ = ``attitude_noise`` / 2: once normalised (as
    :func:`pose_and_twist_from_state` does) a small perturbation n of the quaternion rotates by
    about 2 n⊥, so each component of the rotation vector of the attitude error has σ ≈
    ``attitude_noise`` [rad]. Position, angular velocity and velocity get their σ per
    component, in world. Each σ a finite number >= 0 (ValueError naming it otherwise).
    """
    levels = {
        "position_noise": position_noise,
        "attitude_noise": attitude_noise,
        "angular_velocity_noise": angular_velocity_noise,
        "velocity_noise": velocity_noise,
    }
    for key, value in levels.items():
        check_number(key, value, minimum=0.0, inclusive=True)
    sigmas = (
        [attitude_noise / 2] * 4
        + [position_noise] * 3
        + [angular_velocity_noise] * 3
        + [velocity_noise] * 3
    )
    return RandomNoise(
        size=STATE_SIZE,
        channels=list(range(STATE_SIZE)),
        amplitudes=sigmas,
        sample_period=sample_period,
        distribution="gaussian",
        name=name,
    )


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "add_target",
    "set_target_state",
    "predict_grapple",
    "GrappleTrajectory",
    "TargetPredictor",
    "GrappleReference",
    "make_target_sensor",
    "default_target_file",
]
