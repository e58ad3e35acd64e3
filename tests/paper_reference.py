"""Independent numpy-only reference model of the paper's satellite + 3R arm (test oracle).

Paper: "Input-output decoupling for a 3D free-floating satellite with a 3R manipulator with
state and input disturbances" (``/work/shared/paper/ffsat-3r-io-decoupling-paper.md``).

This module deliberately imports nothing but numpy: it re-derives the paper's model
(sections 2, 3 and 5, Table 2) straight from the equations so that the Drake implementation
can be checked against it.  Equation numbers below refer to the paper.

Coordinates (eq. 6): ``q = (x, y, z, alpha, beta, gamma, q1, q2, q3)``; ``(x, y, z)`` is the
base origin (= base centre of mass) in the world frame, ``(alpha, beta, gamma)`` are XYZ
Euler angles, ``R = Rot(X, alpha) Rot(Y, beta) Rot(Z, gamma)`` (eq. 1).

Exactness: every derivative is exact to machine precision, no real finite differences.

* first derivatives of the transforms, dA_i/dq_j, are analytic (product rule: each elementary
  factor of the chains (1)-(4) depends on at most one coordinate, and the derivatives of
  ``Trans``/``Rot`` are known in closed form);
* second-order quantities (dM/dq for the Christoffel symbols, and P = Jdot qdot) use the
  complex-step method ``f'(x) = Im f(x + i h) / h`` with ``h = 1e-30`` applied to the
  analytic first derivatives.  Everything in the chain is holomorphic (``np.cos``/``np.sin``,
  products, plain transposes -- never ``abs`` or ``conj``), so this is exact to rounding.

Most internal helpers accept a leading batch shape ``(..., 9)`` so that the complex steps in
all nine directions are evaluated in one vectorised pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Complex-step size.  Im(f(x + i h))/h has no subtractive cancellation, so h can be tiny.
COMPLEX_STEP = 1e-30

#: Number of generalized coordinates (eq. 6) and of bodies (base, link 1, link 2, link 3).
NQ = 9
NBODIES = 4

#: Number of elementary factors of the chain from the world to the end of each body
#: (eq. 1: 6 factors; eq. 2: +5; eq. 3: +3; eq. 4: +2).
BODY_CHAIN_LENGTHS = (6, 11, 14, 16)


@dataclass(frozen=True)
class PaperParams:
    """Mass and geometric properties of Table 2 (SI units)."""

    w: float = 0.5  # base width, along the local Y_b axis
    h: float = 0.5  # base height, along the local Z_b axis
    d: float = 0.5  # base depth, along the local X_b axis
    a: float = 0.2  # arm mount offset along X_b
    b: float = 0.2  # arm mount offset along Y_b
    c: float = 0.25  # arm mount offset along Z_b
    m1: float = 1.0  # link masses
    m2: float = 1.0
    m3: float = 1.0
    l1: float = 1.0  # link lengths
    l2: float = 1.0
    l3: float = 1.0
    m_b: float = 35.0  # base mass

    @property
    def link_masses(self) -> tuple[float, float, float]:
        return (self.m1, self.m2, self.m3)

    @property
    def link_lengths(self) -> tuple[float, float, float]:
        return (self.l1, self.l2, self.l3)

    @property
    def body_masses(self) -> tuple[float, float, float, float]:
        """Masses in body order (base, link 1, link 2, link 3)."""
        return (self.m_b, self.m1, self.m2, self.m3)

    @property
    def total_mass(self) -> float:
        return self.m_b + self.m1 + self.m2 + self.m3


DEFAULT_PARAMS = PaperParams()

# ----------------------------------------------------------------------------------------
# Elementary homogeneous transforms (complex-safe, batch-friendly)
# ----------------------------------------------------------------------------------------

_AXES = {"X": 0, "Y": 1, "Z": 2}


def _axis_index(axis) -> int:
    """'X'/'Y'/'Z' (any case) or 0/1/2 -> 0/1/2."""
    if isinstance(axis, str):
        return _AXES[axis.upper()]
    i = int(axis)
    if i not in (0, 1, 2):
        raise ValueError(f"axis must be X, Y, Z or 0, 1, 2; got {axis!r}")
    return i


def _identity(shape, dtype) -> np.ndarray:
    out = np.zeros(tuple(shape) + (4, 4), dtype=dtype)
    out[..., range(4), range(4)] = 1.0
    return out


def Trans(axis, s) -> np.ndarray:  # noqa: N802 (paper notation)
    """Homogeneous translation by ``s`` along ``axis``; shape ``s.shape + (4, 4)``."""
    i = _axis_index(axis)
    s = np.asarray(s)
    out = _identity(s.shape, np.result_type(s, float))
    out[..., i, 3] = s
    return out


def Rot(axis, angle) -> np.ndarray:  # noqa: N802 (paper notation)
    """Homogeneous rotation by ``angle`` about ``axis``; shape ``angle.shape + (4, 4)``."""
    i = _axis_index(axis)
    t = np.asarray(angle)
    out = _identity(t.shape, np.result_type(t, float))
    j, k = (i + 1) % 3, (i + 2) % 3
    cos, sin = np.cos(t), np.sin(t)
    out[..., j, j] = cos
    out[..., j, k] = -sin
    out[..., k, j] = sin
    out[..., k, k] = cos
    return out


def dTrans(axis, s) -> np.ndarray:  # noqa: N802
    """d Trans(axis, s) / ds (a constant matrix with a single 1 at (axis, 3))."""
    i = _axis_index(axis)
    s = np.asarray(s)
    out = np.zeros(s.shape + (4, 4), dtype=np.result_type(s, float))
    out[..., i, 3] = 1.0
    return out


def dRot(axis, angle) -> np.ndarray:  # noqa: N802
    """d Rot(axis, angle) / d angle, in closed form (zero homogeneous row/column)."""
    i = _axis_index(axis)
    t = np.asarray(angle)
    out = np.zeros(t.shape + (4, 4), dtype=np.result_type(t, float))
    j, k = (i + 1) % 3, (i + 2) % 3
    cos, sin = np.cos(t), np.sin(t)
    out[..., j, j] = -sin
    out[..., j, k] = -cos
    out[..., k, j] = cos
    out[..., k, k] = -sin
    return out


# ----------------------------------------------------------------------------------------
# Kinematic chain, eqs. (1)-(5)
# ----------------------------------------------------------------------------------------


def _chain_spec(p: PaperParams):
    """The 16 elementary factors of eqs. (1)-(4), as (kind, axis, coordinate, constant).

    Exactly one of ``coordinate`` (index into q) and ``constant`` is not None.
    """
    return (
        # eq. (1): A_0^b
        ("T", "X", 0, None),
        ("T", "Y", 1, None),
        ("T", "Z", 2, None),
        ("R", "X", 3, None),
        ("R", "Y", 4, None),
        ("R", "Z", 5, None),
        # eq. (2): A_0^1 = A_0^b Trans(X,a) Trans(Y,b) Trans(Z,c) Rot(Z,q1) Trans(X,l1)
        ("T", "X", None, p.a),
        ("T", "Y", None, p.b),
        ("T", "Z", None, p.c),
        ("R", "Z", 6, None),
        ("T", "X", None, p.l1),
        # eq. (3): A_0^2 = A_0^1 Rot(Z,q2) Trans(X,l2) Rot(X,pi/2)
        ("R", "Z", 7, None),
        ("T", "X", None, p.l2),
        ("R", "X", None, np.pi / 2),
        # eq. (4): A_0^3 = A_0^2 Rot(Z,q3) Trans(X,l3)
        ("R", "Z", 8, None),
        ("T", "X", None, p.l3),
    )


def _factors(q, p: PaperParams):
    """Evaluate the elementary factors at ``q`` (shape (..., 9)).

    Returns ``(F, deriv)``: the list of factor matrices and a dict
    ``coordinate -> (factor index, d factor / d coordinate)``.
    """
    q = np.asarray(q)
    batch = q.shape[:-1]
    dtype = np.result_type(q, float)
    factors, deriv = [], {}
    for idx, (kind, axis, coord, const) in enumerate(_chain_spec(p)):
        arg = q[..., coord] if coord is not None else np.full(batch, const, dtype=dtype)
        factors.append(Trans(axis, arg) if kind == "T" else Rot(axis, arg))
        if coord is not None:
            deriv[coord] = (idx, dTrans(axis, arg) if kind == "T" else dRot(axis, arg))
    return factors, deriv


def _body_transforms_batched(q, p: PaperParams) -> np.ndarray:
    """A_0^b, A_0^1, A_0^2, A_0^3 stacked as shape (..., 4, 4, 4)."""
    factors, _ = _factors(q, p)
    out = []
    acc = None
    for n, f in enumerate(factors, start=1):
        acc = f if acc is None else acc @ f
        if n in BODY_CHAIN_LENGTHS:
            out.append(acc)
    return np.stack(out, axis=-3)


def _transform_jacobians_batched(q, p: PaperParams) -> np.ndarray:
    """Analytic dA_i/dq_j for all bodies, shape (..., 4 bodies, 9 coordinates, 4, 4).

    Product rule: if coordinate j lives in factor f of the chain F_0 ... F_{e-1} of body i,
    dA_i/dq_j = (F_0 ... F_{f-1}) dF_f (F_{f+1} ... F_{e-1}), and 0 if f >= e.
    """
    factors, deriv = _factors(q, p)
    q = np.asarray(q)
    batch = q.shape[:-1]
    dtype = np.result_type(q, float)
    # prefix[n] = F_0 ... F_{n-1}
    prefix = [_identity(batch, dtype)]
    for f in factors:
        prefix.append(prefix[-1] @ f)
    left = {j: prefix[f] @ df for j, (f, df) in deriv.items()}
    out = np.zeros(batch + (NBODIES, NQ, 4, 4), dtype=dtype)
    for body, end in enumerate(BODY_CHAIN_LENGTHS):
        # suffix[k] = F_k ... F_{end-1}, built right to left
        suffix = {end: _identity(batch, dtype)}
        for k in range(end - 1, -1, -1):
            suffix[k] = factors[k] @ suffix[k + 1]
        for j, (f, _) in deriv.items():
            if f < end:
                out[..., body, j, :, :] = left[j] @ suffix[f + 1]
    return out


def body_transforms(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """(A_0^b, A_0^1, A_0^2, A_0^3) of eqs. (1)-(4), stacked as shape (4, 4, 4).

    A_0^i is the frame at the *distal end* of link i; A_0^b is at the base COM.
    """
    return _body_transforms_batched(np.asarray(q), params)


def A0b(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:  # noqa: N802
    """Base frame, eq. (1)."""
    return body_transforms(q, params)[0]


def A01(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:  # noqa: N802
    """Frame at the end of link 1, eq. (2)."""
    return body_transforms(q, params)[1]


def A02(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:  # noqa: N802
    """Frame at the end of link 2, eq. (3)."""
    return body_transforms(q, params)[2]


def A03(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:  # noqa: N802
    """End-effector frame, eq. (4)."""
    return body_transforms(q, params)[3]


def transform_jacobians(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """Analytic partial derivatives dA_i/dq_j, shape (4 bodies, 9, 4, 4)."""
    return _transform_jacobians_batched(np.asarray(q), params)


def transform_rates(q, qdot, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """Adot_i = sum_j dA_i/dq_j qdot_j for the four bodies, shape (4, 4, 4)."""
    return np.einsum("bjxy,j->bxy", transform_jacobians(q, params), np.asarray(qdot))


def end_effector_position(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """k(q) of eq. (5): the translation part of A_0^3."""
    return A03(q, params)[:3, 3]


def end_effector_jacobian(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """J(q) = dk/dq (3 x 9), eq. (29), analytic."""
    return transform_jacobians(q, params)[3, :, :3, 3].T


def end_effector_bias_acceleration(q, qdot, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """P = Jdot qdot = qdot^T (d^2 k / dq^2) qdot, eq. (30).

    Exact: Jdot qdot = d/ds [J(q + s qdot) qdot] at s = 0, by complex step on the analytic J.
    """
    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    jac = _transform_jacobians_batched(q + 1j * COMPLEX_STEP * qdot, params)[3, :, :3, 3].T
    return (jac @ qdot).imag / COMPLEX_STEP


# ----------------------------------------------------------------------------------------
# Pseudoinertias, kinetic energy and mass matrix, eqs. (13)-(17)
# ----------------------------------------------------------------------------------------


def pseudoinertia_rod(m: float, length: float) -> np.ndarray:
    """Eq. (13): uniform thin rod along -X from the frame origin (the link's distal end).

    J = integral of r r^T dm with r = (x, 0, 0, 1), x in [-l, 0]:  J_00 = m l^2/3,
    J_03 = J_30 = -m l/2, J_33 = m.
    """
    out = np.zeros((4, 4))
    out[0, 0] = m * length**2 / 3.0
    out[0, 3] = out[3, 0] = -m * length / 2.0
    out[3, 3] = m
    return out


def pseudoinertia_box(m: float, w: float, h: float, d: float) -> np.ndarray:
    """Eq. (14): homogeneous cuboid centred at the frame origin.

    Depth d along X, width w along Y, height h along Z; J = diag(m d^2, m w^2, m h^2, 12 m)/12.
    """
    return np.diag([m * d**2 / 12.0, m * w**2 / 12.0, m * h**2 / 12.0, m])


def pseudoinertias(params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """(J_b, J_1, J_2, J_3) stacked as shape (4, 4, 4), in body order."""
    p = params
    return np.stack(
        [pseudoinertia_box(p.m_b, p.w, p.h, p.d)]
        + [
            pseudoinertia_rod(m, length)
            for m, length in zip(p.link_masses, p.link_lengths, strict=True)
        ]
    )


def kinetic_energy_from_rates(adot, params: PaperParams = DEFAULT_PARAMS) -> float:
    """E = 1/2 sum_i tr(Adot_i J_i Adot_i^T), eqs. (15)-(16), for given Adot (4, 4, 4)."""
    adot = np.asarray(adot)
    jst = pseudoinertias(params)
    return 0.5 * np.einsum("bxy,byz,bxz->", adot, jst, adot)


def kinetic_energy(q, qdot, params: PaperParams = DEFAULT_PARAMS) -> float:
    """Total kinetic energy, eqs. (15)-(16), from the transform rates (not from M)."""
    return float(np.real(kinetic_energy_from_rates(transform_rates(q, qdot, params), params)))


def _mass_matrix_batched(q, p: PaperParams) -> np.ndarray:
    """M_jk = sum_i tr(dA_i/dq_j J_i (dA_i/dq_k)^T), eq. (17); shape (..., 9, 9)."""
    da = _transform_jacobians_batched(q, p)
    da_j = da @ pseudoinertias(p)[:, None, :, :]
    return np.einsum("...bjxz,...bkxz->...jk", da_j, da)


def mass_matrix(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """Inertia matrix M(q) (9 x 9), eq. (17)."""
    return _mass_matrix_batched(np.asarray(q, dtype=float), params)


def mass_matrix_derivatives(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """D[k] = dM/dq_k, shape (9, 9, 9), exact by complex step (all 9 directions batched)."""
    q = np.asarray(q, dtype=float)
    qs = q[None, :] + 1j * COMPLEX_STEP * np.eye(NQ)
    return _mass_matrix_batched(qs, params).imag / COMPLEX_STEP


def christoffel_first_kind(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """c[i, k, j] = c^i_kj = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i), eq. (19)."""
    dm = mass_matrix_derivatives(q, params)  # dm[k, i, j] = dM_ij / dq_k
    return 0.5 * (np.einsum("kij->ikj", dm) + np.einsum("jik->ikj", dm) - np.einsum("ijk->ikj", dm))


def coriolis_matrix(q, qdot, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """C(q, qdot) with C_ij = sum_k c^i_kj qdot_k, eq. (18)."""
    return np.einsum("ikj,k->ij", christoffel_first_kind(q, params), np.asarray(qdot, float))


# ----------------------------------------------------------------------------------------
# Dynamics and input-output decoupling, eqs. (20), (30)-(37)
# ----------------------------------------------------------------------------------------


def forward_dynamics(q, qdot, u, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """qddot = M^-1 ([0; u] - C qdot), eq. (33) (no gravity, no external forces)."""
    tau = np.concatenate([np.zeros(6), np.asarray(u, dtype=float)])
    rhs = tau - coriolis_matrix(q, qdot, params) @ np.asarray(qdot, dtype=float)
    return np.linalg.solve(mass_matrix(q, params), rhs)


def decoupling_terms(q, qdot, params: PaperParams = DEFAULT_PARAMS):
    """Affine output dynamics yddot = F + G [0; u], eqs. (34)-(35).

    Returns ``(F, G)`` with F = P - J M^-1 C qdot (3,) and G = J M^-1 (3 x 9).
    """
    qdot = np.asarray(qdot, dtype=float)
    mass = mass_matrix(q, params)
    jac = end_effector_jacobian(q, params)
    g = np.linalg.solve(mass.T, jac.T).T  # J M^-1 (M symmetric; .T kept for clarity)
    f = end_effector_bias_acceleration(q, qdot, params) - g @ (
        coriolis_matrix(q, qdot, params) @ qdot
    )
    return f, g


def decoupling_torque(q, qdot, v, params: PaperParams = DEFAULT_PARAMS):
    """The paper's input-output decoupling law u = Gbar^-1 (v - F), eqs. (36)-(37).

    Gbar is the last three columns of G (the joint inputs).  Returns ``(u, Gbar)``; with
    this u the end-effector acceleration equals the commanded ``v`` (eq. 38).
    """
    f, g = decoupling_terms(q, qdot, params)
    gbar = g[:, 6:9]
    u = np.linalg.solve(gbar, np.asarray(v, dtype=float) - f)
    return u, gbar


def rk4_step(t, q, qdot, dt, u_func, params: PaperParams = DEFAULT_PARAMS):
    """One classical RK4 step of the paper's model (eq. 33); ``u_func(t, q, qdot) -> u``.

    The input is re-evaluated at every stage (continuous-time feedback).  Returns (q, qdot).
    """

    def f(tt, qq, vv):
        return vv, forward_dynamics(qq, vv, u_func(tt, qq, vv), params)

    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    k1q, k1v = f(t, q, qdot)
    k2q, k2v = f(t + dt / 2, q + dt / 2 * k1q, qdot + dt / 2 * k1v)
    k3q, k3v = f(t + dt / 2, q + dt / 2 * k2q, qdot + dt / 2 * k2v)
    k4q, k4v = f(t + dt, q + dt * k3q, qdot + dt * k3v)
    q_next = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
    qdot_next = qdot + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q_next, qdot_next


# ----------------------------------------------------------------------------------------
# Euler angles and the Drake floating-base state
# ----------------------------------------------------------------------------------------


def rotation_from_euler_xyz(alpha, beta, gamma) -> np.ndarray:
    """R = Rot(X, alpha) Rot(Y, beta) Rot(Z, gamma) (3 x 3), as in eq. (1)."""
    return (Rot("X", alpha) @ Rot("Y", beta) @ Rot("Z", gamma))[..., :3, :3]


def euler_xyz_from_rotation(rot) -> np.ndarray:
    """Inverse of :func:`rotation_from_euler_xyz` on the principal branch.

    beta = asin(R[0,2]) in [-pi/2, pi/2]; alpha = atan2(-R[1,2], R[2,2]) and
    gamma = atan2(-R[0,1], R[0,0]) in (-pi, pi].  Singular (gimbal lock) at cos(beta) = 0.

    Note: the paper (section 2) states 0 < phi < 2 pi, 0 < theta < pi, 0 < psi < 2 pi.  Those
    ranges belong to a proper (symmetric, e.g. ZYZ) Euler sequence; for the Tait-Bryan XYZ
    sequence of eq. (1) they contain the singularity theta = pi/2, so the regular principal
    range |beta| < pi/2 is used here instead.
    """
    rot = np.asarray(rot, dtype=float)
    beta = np.arcsin(np.clip(rot[0, 2], -1.0, 1.0))
    alpha = np.arctan2(-rot[1, 2], rot[2, 2])
    gamma = np.arctan2(-rot[0, 1], rot[0, 0])
    return np.array([alpha, beta, gamma])


def euler_rate_matrix(alpha, beta) -> np.ndarray:
    """E(alpha, beta) with w_W = E (alphadot, betadot, gammadot) for the XYZ sequence.

    Columns: e_x, Rx(alpha) e_y, Rx(alpha) Ry(beta) e_z (world-frame angular velocity);
    det E = cos(beta).
    """
    ca, sa = np.cos(alpha), np.sin(alpha)
    cb, sb = np.cos(beta), np.sin(beta)
    zero, one = 0.0 * ca, 1.0 + 0.0 * ca
    return np.array(
        [
            [one, zero, sb],
            [zero, ca, -sa * cb],
            [zero, sa, ca * cb],
        ]
    )


def paper_coordinates(p_WB, R_WB, w_WB, v_WB, q_r, v_r):  # noqa: N803 (Drake notation)
    """Drake-style floating-base state -> the paper's (q, qdot), eqs. (6)-(7).

    p_WB: base origin (= base COM) in world; R_WB: base rotation (3 x 3); w_WB: base angular
    velocity expressed in WORLD; v_WB: base origin velocity in world; q_r, v_r: joint
    angles and rates.  The base frame must be the paper's X_bY_bZ_b (cuboid depth d along
    X_b).  Raises ValueError at gimbal lock (|cos beta| < 1e-9).
    """
    euler = euler_xyz_from_rotation(R_WB)
    emat = euler_rate_matrix(euler[0], euler[1])
    if abs(np.cos(euler[1])) < 1e-9:
        raise ValueError("XYZ Euler angles are singular at beta = +-pi/2 (gimbal lock)")
    euler_rates = np.linalg.solve(emat, np.asarray(w_WB, dtype=float))
    q = np.concatenate([np.asarray(p_WB, float), euler, np.asarray(q_r, float)])
    qdot = np.concatenate([np.asarray(v_WB, float), euler_rates, np.asarray(v_r, float)])
    return q, qdot


def drake_coordinates(q, qdot):
    """Inverse of :func:`paper_coordinates`: returns (p_WB, R_WB, w_WB, v_WB, q_r, v_r)."""
    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    rot = rotation_from_euler_xyz(q[3], q[4], q[5])
    w_world = euler_rate_matrix(q[3], q[4]) @ qdot[3:6]
    return q[:3].copy(), rot, w_world, qdot[:3].copy(), q[6:].copy(), qdot[6:].copy()


# ----------------------------------------------------------------------------------------
# Centre of mass and momenta, computed from the transforms (not from M)
# ----------------------------------------------------------------------------------------


def body_com_points(params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """Homogeneous COM of each body in its own frame, shape (4, 4).

    Base: origin.  Rod i: middle of the link, at -l_i/2 along X of its distal-end frame.
    """
    pts = np.zeros((NBODIES, 4))
    pts[:, 3] = 1.0
    pts[1:, 0] = [-length / 2.0 for length in params.link_lengths]
    return pts


def center_of_mass(q, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """System centre of mass in world: sum_i m_i A_i r_i / sum_i m_i."""
    a = body_transforms(q, params)
    pts = np.einsum("bxy,by->bx", a, body_com_points(params))[:, :3]
    masses = np.asarray(params.body_masses)
    return masses @ pts / masses.sum()


def linear_momentum(q, qdot, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """Total linear momentum sum_i m_i (Adot_i r_i) in world."""
    vel = np.einsum("bxy,by->bx", transform_rates(q, qdot, params), body_com_points(params))
    return np.asarray(params.body_masses) @ vel[:, :3]


def angular_momentum_about_com(q, qdot, params: PaperParams = DEFAULT_PARAMS) -> np.ndarray:
    """Total angular momentum about the system COM, in world.

    For each body, with p = A r and pdot = Adot r (homogeneous r in the body frame),
    K = integral p pdot^T dm = (A J Adot^T)[:3, :3] and integral pdot dm = (Adot J e_4)[:3],
    so integral (p - c) x pdot dm = vee(K - c (m v)^T) with vee(K)_x = K_yz - K_zy, etc.
    This uses only the transforms and the pseudoinertias (13)-(14).
    """
    a = body_transforms(q, params)
    adot = transform_rates(q, qdot, params)
    jst = pseudoinertias(params)
    com = center_of_mass(q, params)
    k = np.einsum("bxy,byz,bwz->xw", a, jst, adot)[:3, :3]
    mom = np.einsum("bxy,by->x", adot, jst[:, :, 3])[:3]
    k = k - np.outer(com, mom)
    return np.array([k[1, 2] - k[2, 1], k[2, 0] - k[0, 2], k[0, 1] - k[1, 0]])
