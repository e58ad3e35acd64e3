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

Consistency: an estimated π need not be a body. :func:`project_to_physical` takes the
nearest physical one: π is physical exactly when its pseudo-inertia J(π) (4 x 4, linear in π;
Wensing, Kim and Slotine, IEEE RA-L 2017) is positive semidefinite, which holds m ≥ 0 and the
inertia about the centre of mass to the triangle inequality; the projection is J's nearest
positive semidefinite matrix in the Frobenius norm (its negative eigenvalues set to 0). An
estimate with no positive mass even then is refused (NaN).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RotationalInertia, SpatialInertia, UnitInertia
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from ffsat_drake.plant import check_plant, joint_position_indices
from ffsat_drake.util import check_number, is_integer

#: The order of π (the payload's parameters in its grasp frame F, about F's origin).
PARAMETER_NAMES = ("m", "m*c_x", "m*c_y", "m*c_z", "I_xx", "I_yy", "I_zz", "I_xy", "I_xz", "I_yz")
NUM_PARAMETERS = len(PARAMETER_NAMES)
#: The joint-angle step [rad] of :meth:`MomentumRegressor.calc`'s second differences: their
#: truncation error is ~1e-7 of the curvature, their rounding 1e-16 / step² of the momentum.
ANGLE_STEP = 1e-3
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
        self._joint_q = joint_position_indices(plant)

    def calc(self, x: np.ndarray, *, angle_variance: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(Y, h) at the plant state x = [q; v]: Y 6 x 10, h 6 (rotational, translational).

        With ``angle_variance`` σ² > 0 [rad²] (x's joint angles measured with independent
        zero-mean errors of that variance), less their second-order mean ½ σ² Σ_j ∂²/∂q_j²
        (central differences, step :data:`ANGLE_STEP`): Y and h are nonlinear in q, so noisy
        angles bias them by that much on average, which the instrument cannot remove (it is
        the same at every sample); corrected, their mean is the true state's to O(σ⁴). The
        rates need none: Y and h are linear in v."""
        Y, h = self._calc(x)
        if angle_variance > 0:
            curvature_Y, curvature_h = np.zeros_like(Y), np.zeros_like(h)
            for j in self._joint_q:
                for sign in (1.0, -1.0):
                    moved = np.array(x, dtype=float)
                    moved[j] += sign * ANGLE_STEP
                    Y_j, h_j = self._calc(moved)
                    curvature_Y += Y_j - Y
                    curvature_h += h_j - h
            scale = 0.5 * angle_variance / ANGLE_STEP**2
            Y, h = Y - scale * curvature_Y, h - scale * curvature_h
        return Y, h

    def _calc(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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

    def frame_origin(self, x: np.ndarray) -> np.ndarray:
        """p_WoFo_W [m]: where the payload's frame F is at the plant state x."""
        self._plant.SetPositionsAndVelocities(self._context, x)
        return self._frame.CalcPoseInWorld(self._context).translation()

    def stack(self, states: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The regressors and momenta of several states, stacked: (6K x 10, 6K)."""
        pairs = [self.calc(np.asarray(x, dtype=float)) for x in states]
        return np.vstack([Y for Y, _ in pairs]), np.concatenate([h for _, h in pairs])


def about_point(Y: np.ndarray, h: np.ndarray, p_WP: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Y, h) of :meth:`MomentumRegressor.calc` (about Wo) about the point P at p_WP [m, in
    world] instead: the rotational rows minus p_WP × the translational ones. Zero momentum is
    zero about every point."""
    shift = np.eye(6)
    shift[:3, 3:] = -_skew(np.asarray(p_WP, dtype=float))
    return shift @ Y, shift @ h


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


class MomentumPayloadEstimator(LeafSystem):
    """The held payload's 10 inertial parameters from momentum conservation, by instrumental
    variables: the regressor of the previous samples is the instrument.

    .. pydrake_system::

        name: MomentumPayloadEstimator
        input_ports:
        - measured_state
        output_ports:
        - payload_estimate
        - payload_covariance

    ``measured_state`` is the plant's state x = [q; v] as measured (joint sensor and base
    sensor, noise included). Every ``period`` from ``start`` to ``start + duration`` (both
    included) the sample k gives Y_k π = −h_k (:class:`MomentumRegressor`; zero momentum: the
    robot started at rest). The noise of the measured rates and angles is in Y_k as well as in
    h_k (errors in variables), so least squares, π = −(Σ YᵀY)⁻¹ Σ Yᵀh, is biased: on the
    paper's robot under Table 1's scenario 4 noise the mass came out 1.2–5 % low, 30–40 σ.
    The instrument Z_k = Y_{k−l}, the regressor ``lag`` samples earlier, is as correlated with
    Y_k as the motion is smooth and, the noise being drawn afresh every ``lag`` samples,
    independent of the noise in sample k, so

        π̂ = −(Σ Z_kᵀ Y_k)⁻¹ Σ Z_kᵀ h_k

    is consistent (it is least squares exactly when there is no noise). Both are taken about
    the point where the payload's frame was at sample k − l (:func:`about_point`), not about
    Wo: about Wo the rotational rows carry the lever arm p_WoFo × the translational ones, whose
    noise (1 cm at the payload from 0.01 rad at the joints) buries the payload's own I_o ω;
    about Fo the inertia's σ is 15 times smaller (the paper's robot, scenario 4's noise, 10 s),
    the mass's half. (The point is the earlier sample's, so independent of sample k's noise.)
    What no instrument removes, the angle noise's second-order mean in Y and h (the same at
    every sample; I_xx came out 4–5 σ low), is subtracted from each sample
    (``angle_variance``, :meth:`MomentumRegressor.calc`).

    Discrete state: the sums Σ ZᵀY, Σ Zᵀh, the columns' Σ Z², Σ Y², Σ vec(G) vec(G)ᵀ of
    G = Zᵀ[Y h] (110 x 110), their count N, and the last ``lag`` regressors (each about its
    frame origin) with those origins. Outputs, from the samples so far:

    - ``payload_estimate`` (10, :data:`PARAMETER_NAMES`): π̂ projected onto the nearest
      physical one (:func:`project_to_physical`); NaN while the samples leave a parameter
      unobservable (Σ ZᵀY's singular values, rows and columns scaled to unit Z and Y column
      norms, below ``DEFAULT_RCOND``² of the largest) or if the projection refuses.
    - ``payload_covariance`` (100: the 10 x 10 matrix, row-major): the sandwich (White's,
      robust to errors that differ between the six momentum components and with the motion)
      (ΣZᵀY)⁻¹ (Σ Zᵀ r rᵀ Z) (ΣZᵀY)⁻ᵀ of the unprojected π̂, r = Y π̂ + h each sample's
      residual; NaN with the estimate. The errors r_k are independent (each sample's own
      noise), so it is the scatter of π̂ between runs.

    Noise that is not drawn afresh (an encoder's quantisation, a filtered rate) correlates
    the instrument with the error and leaves a bias.
    """

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        frame: str,
        start: float,
        duration: float,
        period: float,
        lag: int,
        angle_variance: float,
        model_context: Context | None = None,
    ):
        """Args:
        plant: the robot's finalised MultibodyPlant (its state layout and kinematics).
        frame: the frame the payload is held at (F of :data:`PARAMETER_NAMES`).
        start, duration: the window [s] (start >= 0, duration > 0).
        period: the sample period [s] (> 0).
        lag: the instrument's lag in samples (an integer >= 1): at least the noise's sample
            period over ``period``.
        angle_variance: the variance [rad²] of the measured joint angles' noise (>= 0), whose
            second-order bias each sample's Y and h are corrected for
            (:meth:`MomentumRegressor.calc`).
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
        if not (is_integer(lag) and lag >= 1):
            raise ValueError(f"lag = {lag!r}; expected an integer >= 1")
        self._lag = int(lag)
        self._angle_variance = check_number(
            "angle_variance", angle_variance, minimum=0.0, inclusive=True, unit=" rad²"
        )
        n = NUM_PARAMETERS
        self._measured_state = self.DeclareVectorInputPort(
            "measured_state", plant.num_multibody_states()
        )
        self._sums = self.DeclareDiscreteState(n * n + 3 * n + (n * (n + 1)) ** 2 + 1)
        # Y_{k-l..k-1} (each about its own frame origin) and those origins, then the count.
        self._previous = self.DeclareDiscreteState((6 * n + 3) * self._lag + 1)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, self._start, self._accumulate)
        # One solve per update, shared by the two outputs.
        self._solution = self.DeclareCacheEntry(
            "the estimate and its covariance",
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

    def _unpack(self, context: Context) -> list[np.ndarray]:
        """[ΣZᵀY (10 x 10), ΣZᵀh, ΣZ², ΣY² (10 each), Σ vec(G) vec(G)ᵀ (110 x 110), [N]]."""
        n, m = NUM_PARAMETERS, NUM_PARAMETERS * (NUM_PARAMETERS + 1)
        z = context.get_discrete_state(self._sums).value()
        sizes = np.cumsum([n * n, n, n, n, m * m])
        ZY, Zh, ZZ, YY, GG, count = np.split(z, sizes)
        return [ZY.reshape(n, n), Zh, ZZ, YY, GG.reshape(m, m), count]

    def _accumulate(self, context: Context, state) -> None:
        if context.get_time() > self._end + 1e-9 * self._period:
            return
        x = self._measured_state.Eval(context)
        Y, h = self._regressor.calc(x, angle_variance=self._angle_variance)
        p_WF = self._regressor.frame_origin(x)
        previous = context.get_discrete_state(self._previous).value()
        seen, history = previous[-1], previous[:-1].reshape(self._lag, 6 * NUM_PARAMETERS + 3)
        own = np.concatenate([about_point(Y, h, p_WF)[0].ravel(), p_WF])
        state.set_value(self._previous, np.concatenate([history[1:].ravel(), own, [seen + 1]]))
        if seen < self._lag:  # no instrument yet
            return
        Z, p_WF = history[0, :-3].reshape(6, NUM_PARAMETERS), history[0, -3:]
        Y, h = about_point(Y, h, p_WF)
        G = (Z.T @ np.column_stack([Y, h])).ravel()
        ZY, Zh, ZZ, YY, GG, count = self._unpack(context)
        sums = (ZY + Z.T @ Y, Zh + Z.T @ h, ZZ + (Z**2).sum(0), YY + (Y**2).sum(0))
        sums += (GG + np.outer(G, G), count + 1)
        state.set_value(self._sums, np.concatenate([part.ravel() for part in sums]))

    def _resolve(self, context: Context, value: AbstractValue) -> None:
        """The cache's (the sums' bytes, solution): solved again only if the sums changed (the
        periodic update rewrites the state at every tick, after the window too, unchanged)."""
        key = context.get_discrete_state(self._sums).value().tobytes()
        if value.get_value()[0] != key:
            value.set_value((key, self._solve(context)))

    def _solve(self, context: Context) -> tuple[np.ndarray, np.ndarray] | None:
        """(π̂, covariance), or None while the samples do not determine π."""
        ZY, Zh, ZZ, YY, GG, (count,) = self._unpack(context)
        n = NUM_PARAMETERS
        z_scale, y_scale = np.sqrt(ZZ), np.sqrt(YY)
        if count * 6 <= n or np.any(z_scale == 0) or np.any(y_scale == 0):
            return None
        scaled = ZY / np.outer(z_scale, y_scale)  # of the unit-norm columns of Z and Y
        s = np.linalg.svd(scaled, compute_uv=False)
        if s[-1] < DEFAULT_RCOND**2 * s[0]:
            return None
        inverse = np.linalg.inv(scaled) / np.outer(y_scale, z_scale)  # (ΣZᵀY)⁻¹
        pi = -inverse @ Zh
        p = np.append(pi, 1.0)  # Zᵀr = G p, so Σ Zᵀ r rᵀ Z = Σ G p pᵀ Gᵀ
        meat = np.einsum("acbd,c,d->ab", GG.reshape(n, n + 1, n, n + 1), p, p)
        return pi, inverse @ meat @ inverse.T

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
    "ANGLE_STEP",
    "DEFAULT_RCOND",
    "IdentificationError",
    "MomentumPayloadEstimator",
    "MomentumRegressor",
    "about_point",
    "NUM_PARAMETERS",
    "PARAMETER_NAMES",
    "check_observable",
    "is_physical",
    "parameters_of",
    "payload_parameters",
    "project_to_physical",
    "pseudo_inertia",
    "spatial_inertia_of",
    "unobservable_parameters",
]
