"""Identifying a captured object's inertial parameters from the robot's own motion, by momentum
conservation (Murotsu et al. 1993; Rackl, Lampariello and Albu-Schäffer, IFAC 2013).

Why momentum and not the joint torques: in free flight the system's spatial momentum is
conserved, and it is zero when the robot starts at rest. The momentum is linear in the held
object's 10 inertial parameters π, so at every sample of the measured state

    Y(q, v) π = −h(q, v),

with h the momentum of the robot alone (its model, known) and Y the payload's momentum per
parameter. The equation needs positions and velocities only: no accelerations (which the
noisy rates would have to be differentiated for) and no torques (whose noise, δu, would enter
the equation); the torque regressor needs both.

π, in this order (:data:`PARAMETER_NAMES`), in the grasp frame F (the frame the payload is held
at, ``plant.attach_payload``'s ``frame``), about F's origin Fo:

    π = (m, m c_x, m c_y, m c_z, I_xx, I_yy, I_zz, I_xy, I_xz, I_yz),

m the mass [kg], c = p_FoPcm_F its centre of mass [m], I_o = I_PFo_F its rotational inertia about
Fo [kg m²] (the products with Drake's sign: I_xy = −Σ m x y). Momentum about the world origin
Wo, expressed in world, (rotational, translational) as Drake's ``SpatialMomentum``.

Consistency: a least-squares π need not be a body. :func:`project_to_physical` takes the
nearest physical one: π is physical exactly when its pseudo-inertia J(π) (4 x 4, linear in π;
Wensing, Kim and Slotine, IEEE RA-L 2017) is positive semidefinite, which holds m ≥ 0 and the
inertia about the centre of mass to the triangle inequality; the projection is J's nearest
positive semidefinite matrix in the Frobenius norm (its negative eigenvalues set to 0). An
estimate with no positive mass even then is refused (NaN).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RotationalInertia, SpatialInertia, UnitInertia
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from ffsat_drake.plant import (
    base_velocity_indices,
    check_plant,
    joint_position_indices,
    joint_velocity_indices,
)
from ffsat_drake.util import check_number, is_integer

#: The order of π (the payload's parameters in its grasp frame F, about F's origin).
PARAMETER_NAMES = ("m", "m*c_x", "m*c_y", "m*c_z", "I_xx", "I_yy", "I_zz", "I_xy", "I_xz", "I_yz")
NUM_PARAMETERS = len(PARAMETER_NAMES)
#: Relative singular value (of the stacked regressor, its columns scaled to unit norm) below
#: which a direction of π counts as unobservable: a measurement error of 0.1 % of the momentum
#: would move it by its own size. (The paper's robot with the payload at the tip: 0.023 with
#: every joint excited, 7e-6 with joint 1 alone.)
DEFAULT_RCOND = 1e-3


class IdentificationError(ValueError):
    """An excitation leaves a parameter unobservable (the message names it)."""


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def parameters_of(M_PFo_F: SpatialInertia) -> np.ndarray:
    """π (:data:`PARAMETER_NAMES`) of a body's spatial inertia about Fo, expressed in F."""
    m = M_PFo_F.get_mass()
    I_o = M_PFo_F.CalcRotationalInertia().CopyToFullMatrix3()
    return np.concatenate(
        [[m], m * M_PFo_F.get_com(), np.diag(I_o), [I_o[0, 1], I_o[0, 2], I_o[1, 2]]]
    )


def payload_parameters(
    *, mass: float, inertia: Sequence[float], offset: Sequence[float]
) -> np.ndarray:
    """π of the payload ``plant.attach_payload`` holds with the same arguments: ``mass`` [kg],
    principal moments ``inertia`` [kg m²] about its centre of mass along F's axes, the centre of
    mass at ``offset`` [m] in F."""
    return parameters_of(
        SpatialInertia.MakeFromCentralInertia(
            float(mass), np.asarray(offset, dtype=float), RotationalInertia(*map(float, inertia))
        )
    )


def spatial_inertia_of(parameters: Sequence[float]) -> SpatialInertia:
    """The SpatialInertia M_PFo_F of π (m > 0; Drake checks that it is physical)."""
    p = np.asarray(parameters, dtype=float)
    return SpatialInertia(p[0], p[1:4] / p[0], UnitInertia(*(p[4:] / p[0])))


def _split(parameters: Sequence[float]) -> tuple[float, np.ndarray, np.ndarray]:
    p = np.asarray(parameters, dtype=float)
    I_o = np.array([[p[4], p[7], p[8]], [p[7], p[5], p[9]], [p[8], p[9], p[6]]])
    return float(p[0]), p[1:4].copy(), I_o


def pseudo_inertia(parameters: Sequence[float]) -> np.ndarray:
    """J(π) = [[½ tr(I_o) 1 − I_o, m c], [(m c)ᵀ, m]] (4 x 4, linear in π): the second moments
    ∫ [r; 1][r; 1]ᵀ dm of the body. π is physical exactly when J ⪰ 0."""
    m, h, I_o = _split(parameters)
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(I_o) * np.eye(3) - I_o
    J[:3, 3] = J[3, :3] = h
    J[3, 3] = m
    return J


def _parameters_of_pseudo_inertia(J: np.ndarray) -> np.ndarray:
    S = J[:3, :3]
    I_o = np.trace(S) * np.eye(3) - S
    return np.concatenate([[J[3, 3]], J[:3, 3], np.diag(I_o), [I_o[0, 1], I_o[0, 2], I_o[1, 2]]])


def is_physical(parameters: Sequence[float], *, tolerance: float = 1e-12) -> bool:
    """m > 0 and J(π) ⪰ 0 (to ``tolerance`` times its largest eigenvalue): a positive mass whose
    inertia about its centre of mass keeps the triangle inequality."""
    J = pseudo_inertia(parameters)
    eigenvalues = np.linalg.eigvalsh(J)
    return J[3, 3] > 0 and eigenvalues[0] >= -tolerance * max(abs(eigenvalues).max(), 1e-300)


def project_to_physical(parameters: Sequence[float]) -> np.ndarray:
    """The physical π nearest ``parameters``: J's negative eigenvalues set to 0, the nearest
    J ⪰ 0 in the Frobenius norm (π itself if it is physical). NaN (refused) if the result has
    no positive mass or ``parameters`` are not finite."""
    p = np.asarray(parameters, dtype=float)
    if not np.all(np.isfinite(p)):
        return np.full(NUM_PARAMETERS, np.nan)
    J = pseudo_inertia(p)
    eigenvalues, V = np.linalg.eigh(J)
    if eigenvalues[0] >= 0:
        return p.copy()
    projected = _parameters_of_pseudo_inertia((V * np.maximum(eigenvalues, 0.0)) @ V.T)
    return projected if projected[0] > 0 else np.full(NUM_PARAMETERS, np.nan)


class MomentumRegressor:
    """The system's spatial momentum about Wo, in world, as h(q, v) + Y(q, v) π: h is the
    robot's without the payload (the mass properties of ``model_context``), Y (6 x 10) the
    payload's per parameter (:data:`PARAMETER_NAMES`), held at ``frame``.

    The payload's momentum about Fo in F is (I_o ω + m c × v, m v + ω × m c), with
    (ω, v) = V_WF_F the frame's spatial velocity; re-expressed in world and shifted to Wo
    (rotational += p_WoFo × translational), each term is one column of Y."""

    def __init__(self, *, plant: MultibodyPlant, frame: str, model_context: Context | None = None):
        self._plant = check_plant(plant)
        if not plant.HasFrameNamed(frame):
            raise ValueError(f"frame = {frame!r}: the plant has no such frame")
        self._frame = plant.GetFrameByName(frame)
        self._context = (
            plant.CreateDefaultContext() if model_context is None else model_context.Clone()
        )

    def calc(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Y, h) at the plant state x = [q; v]: Y 6 x 10, h 6 (rotational, translational)."""
        plant, context = self._plant, self._context
        plant.SetPositionsAndVelocities(context, x)
        h = plant.CalcSpatialMomentumInWorldAboutPoint(context, np.zeros(3)).get_coeffs()
        X_WF = self._frame.CalcPoseInWorld(context)
        V_WF_W = self._frame.CalcSpatialVelocityInWorld(context)
        R_WF = X_WF.rotation().matrix()
        w_W, v_W = V_WF_W.rotational(), V_WF_W.translational()
        wx, wy, wz = R_WF.T @ w_W
        # I_o ω in F as a matrix times (I_xx, I_yy, I_zz, I_xy, I_xz, I_yz).
        A = np.array(
            [[wx, 0, 0, wy, wz, 0], [0, wy, 0, wx, 0, wz], [0, 0, wz, 0, wx, wy]], dtype=float
        )
        Y = np.zeros((6, NUM_PARAMETERS))
        Y[3:, 0] = v_W
        Y[3:, 1:4] = _skew(w_W) @ R_WF
        Y[:3, 1:4] = -_skew(v_W) @ R_WF
        Y[:3, 4:] = R_WF @ A
        Y[:3] += _skew(X_WF.translation()) @ Y[3:]
        return Y, h

    def stack(self, states: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The regressors and momenta of several states, stacked: (6K x 10, 6K)."""
        pairs = [self.calc(np.asarray(x, dtype=float)) for x in states]
        return np.vstack([Y for Y, _ in pairs]), np.concatenate([h for _, h in pairs])


def unobservable_parameters(Y: np.ndarray, *, rcond: float = DEFAULT_RCOND) -> list[str]:
    """The parameters a stacked regressor ``Y`` (6K x 10) cannot tell: those with a component
    along a direction of π whose singular value (columns scaled to unit norm, relative to the
    largest) is below ``rcond``. A zero column is unobservable outright."""
    Y = np.asarray(Y, dtype=float)
    norms = np.linalg.norm(Y, axis=0)
    scaled = Y[:, norms > 0] / norms[norms > 0]
    names = np.array(PARAMETER_NAMES)
    weak = set(names[norms == 0])
    if scaled.size:
        _, s, Vt = np.linalg.svd(scaled, full_matrices=True)
        s = np.concatenate([s, np.zeros(Vt.shape[0] - len(s))])
        null = Vt[s < rcond * max(s[0], 1e-300)]
        involved = np.abs(null).max(axis=0) > 1e-6 if len(null) else np.zeros(0, bool)
        weak |= set(names[norms > 0][involved])
    return [name for name in PARAMETER_NAMES if name in weak]


def check_observable(Y: np.ndarray, *, rcond: float = DEFAULT_RCOND) -> None:
    """IdentificationError, one line naming them, if ``Y`` leaves parameters unobservable."""
    weak = unobservable_parameters(Y, rcond=rcond)
    if weak:
        raise IdentificationError(
            f"the excitation leaves {', '.join(weak)} unobservable (relative singular value of "
            f"the regressor < {rcond:g}); excite more joints, longer or with a larger amplitude"
        )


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


class MomentumPayloadEstimator(LeafSystem):
    """The held payload's 10 inertial parameters by least squares on momentum conservation.

    .. pydrake_system::

        name: MomentumPayloadEstimator
        input_ports:
        - measured_state
        output_ports:
        - payload_estimate
        - payload_covariance

    ``measured_state`` is the plant's state x = [q; v] as measured (joint sensor and base
    sensor, noise included). Every ``period`` from ``start`` to ``start + duration`` (both
    included) it adds the sample's Y π = −h (:class:`MomentumRegressor`; zero momentum: the
    robot started at rest) to the normal equations Σ YᵀY π = −Σ Yᵀh (discrete state: ΣYᵀY,
    ΣYᵀh, Σhᵀh and the count N). Outputs, from the samples so far:

    - ``payload_estimate`` (10, :data:`PARAMETER_NAMES`): the least-squares π̂ projected onto
      the nearest physical one (:func:`project_to_physical`); NaN while the samples leave a
      parameter unobservable (:func:`unobservable_parameters`) or if the projection refuses.
    - ``payload_covariance`` (100: the 10 x 10 matrix, row-major): σ̂² (ΣYᵀY)⁻¹ of the
      unprojected π̂, with σ̂² = ‖Y π̂ + h‖² / (6N − 10) the residual variance pooled over the
      six momentum components (ordinary least squares: it takes their errors as independent
      and alike, which the noise only approximates); NaN with the estimate.

    Noise in the measured rates enters Y as well as h (errors in variables): least squares is
    then biased by O(noise²), which the covariance leaves out. On the paper's robot with the
    issue's payload and excitation, at 1e-5 rad/s of joint and gyro noise, the mass comes out
    1.6e-4 of itself (≈ 1 σ) low (6e-5 from the joint rates, 1e-4 from the gyro); a larger
    excitation shrinks it as (noise / rate)².
    """

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        frame: str,
        start: float,
        duration: float,
        period: float,
        model_context: Context | None = None,
    ):
        """Args:
        plant: the robot's finalised MultibodyPlant (its state layout and kinematics).
        frame: the frame the payload is held at (F of :data:`PARAMETER_NAMES`).
        start, duration: the window [s] (start >= 0, duration > 0).
        period: the sample period [s] (> 0).
        model_context: a context of ``plant`` with the robot's mass properties without the
            payload (the plant's own if None).
        """
        LeafSystem.__init__(self)
        self._regressor = MomentumRegressor(plant=plant, frame=frame, model_context=model_context)
        self._start = check_number("start", start, minimum=0.0, inclusive=True, unit=" s")
        self._end = self._start + check_number(
            "duration", duration, minimum=0.0, inclusive=False, unit=" s"
        )
        self._period = check_number("period", period, minimum=0.0, inclusive=False, unit=" s")
        n = NUM_PARAMETERS
        self._measured_state = self.DeclareVectorInputPort(
            "measured_state", plant.num_multibody_states()
        )
        self._sums = self.DeclareDiscreteState(n * n + n + 2)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, self._start, self._accumulate)
        # One solve of the normal equations per update, shared by the two outputs.
        self._solution = self.DeclareCacheEntry(
            "the least-squares estimate and its covariance",
            ValueProducer(allocate=lambda: AbstractValue.Make((None, None)), calc=self._resolve),
            {self.discrete_state_ticket(self._sums)},
        )
        tickets = {self._solution.ticket()}
        self._estimate_output = self.DeclareVectorOutputPort(
            "payload_estimate", n, self._calc_estimate, prerequisites_of_calc=tickets
        )
        self._covariance_output = self.DeclareVectorOutputPort(
            "payload_covariance", n * n, self._calc_covariance, prerequisites_of_calc=tickets
        )

    def get_measured_state_input_port(self):
        return self._measured_state

    def get_payload_estimate_output_port(self):
        return self._estimate_output

    def get_payload_covariance_output_port(self):
        return self._covariance_output

    def _unpack(self, context: Context) -> tuple[np.ndarray, np.ndarray, float, float]:
        n = NUM_PARAMETERS
        z = context.get_discrete_state(self._sums).value()
        return z[: n * n].reshape(n, n), z[n * n : n * n + n], z[-2], z[-1]

    def _accumulate(self, context: Context, discrete_state) -> None:
        if context.get_time() > self._end + 1e-9 * self._period:
            return
        Y, h = self._regressor.calc(self._measured_state.Eval(context))
        A, b, c, count = self._unpack(context)
        update = np.concatenate([(A + Y.T @ Y).ravel(), b + Y.T @ h, [c + h @ h, count + 1]])
        discrete_state.set_value(self._sums, update)

    def _resolve(self, context: Context, value: AbstractValue) -> None:
        """The cache's (the sums' bytes, solution): solved again only if the sums changed (the
        periodic update rewrites the state at every tick, after the window too, unchanged)."""
        key = context.get_discrete_state(self._sums).value().tobytes()
        if value.get_value()[0] != key:
            value.set_value((key, self._solve(context)))

    def _solve(self, context: Context) -> tuple[np.ndarray, np.ndarray] | None:
        """(π̂, covariance) of the least-squares problem, or None while it is not determined."""
        A, b, c, count = self._unpack(context)
        n = NUM_PARAMETERS
        scale = np.sqrt(np.diag(A))
        if count * 6 <= n or np.any(scale == 0):
            return None
        A_scaled = A / np.outer(scale, scale)  # unit diagonal: the column-scaled regressor's
        eigenvalues = np.linalg.eigvalsh(A_scaled)
        if eigenvalues[0] < DEFAULT_RCOND**2 * eigenvalues[-1]:
            return None
        inverse = np.linalg.inv(A_scaled) / np.outer(scale, scale)
        pi = -inverse @ b
        residual = max(c + 2 * pi @ b + pi @ A @ pi, 0.0)  # ‖Yπ + h‖² summed
        return pi, inverse * residual / (6 * count - n)

    def _calc_estimate(self, context: Context, output: BasicVector) -> None:
        solved = self._solution.Eval(context)[1]
        output.SetFromVector(
            np.full(NUM_PARAMETERS, np.nan) if solved is None else project_to_physical(solved[0])
        )

    def _calc_covariance(self, context: Context, output: BasicVector) -> None:
        solved = self._solution.Eval(context)[1]
        nan = np.full(NUM_PARAMETERS**2, np.nan)
        output.SetFromVector(nan if solved is None else solved[1].ravel())


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "DEFAULT_RCOND",
    "ExcitationSource",
    "IdentificationError",
    "JointExcitation",
    "MomentumPayloadEstimator",
    "MomentumRegressor",
    "NUM_PARAMETERS",
    "PARAMETER_NAMES",
    "check_observable",
    "is_physical",
    "parameters_of",
    "payload_parameters",
    "planned_states",
    "project_to_physical",
    "pseudo_inertia",
    "spatial_inertia_of",
    "unobservable_parameters",
]
