"""The decoupling law's arithmetic (``io_decoupling``), compiled by numba: in Python (numpy calls
on 3- and 9-vectors, or Python floats) it cost ~15 us per evaluation, more than the Drake calls
it follows; compiled it is ~1.5 us, call included (benchmarks/RESULTS.md). Compiled on first use
and cached on disk.

:func:`square_law_3` is the paper's shape (n = m = 3) in closed form; :func:`general_law` any
n >= m, with LAPACK. Both write [u, e, ė, cond₂(Ḡ), σ_min(Ḡ)] into ``result``.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def _lambda_max(s00: float, s01: float, s02: float, s11: float, s12: float, s22: float) -> float:
    """The largest eigenvalue of the symmetric 3x3 matrix [[s00, s01, s02], [., s11, s12],
    [., ., s22]], in closed form (the trigonometric solution of its characteristic cubic, in
    the well-scaled form B = (S - qI)/p)."""
    q = (s00 + s11 + s22) / 3.0
    a, b, c = s00 - q, s11 - q, s22 - q
    p = math.sqrt((a * a + b * b + c * c + 2.0 * (s01 * s01 + s02 * s02 + s12 * s12)) / 6.0)
    if p == 0.0:  # S = qI
        return q
    a, b, c, s01, s02, s12 = a / p, b / p, c / p, s01 / p, s02 / p, s12 / p
    r = 0.5 * (a * (b * c - s12 * s12) - s01 * (s01 * c - s12 * s02) + s02 * (s01 * s12 - b * s02))
    return q + 2.0 * p * math.cos(math.acos(min(1.0, max(-1.0, r))) / 3.0)


@numba.njit(cache=True)
def square_law_3(x, desired, p_WE, J, Jdot_v, M, Cv, K, B, result, G) -> float:
    """The paper's shape (one position task, three joints): writes
    result = [u, e, ė, cond₂(Ḡ), σ_min(Ḡ)] and G = Ḡ, from the estimated state x = [q; v], the
    desired [y_d; ẏ_d; ÿ_d], the plant's p_WE (3x1), J (3 x nv), J̇v (3x1), M, C v and B at x,
    and K = [Kp, Kd]:

        e = [p_WE - y_d; J v - ẏ_d],   w = ÿ_d - K e - J̇v + J M⁻¹ C v,
        Ḡ = J M⁻¹ B,   u = Ḡ⁻¹ w.

    J M⁻¹ by Cholesky of M (symmetric positive definite); u = adj(Ḡ) w / det(Ḡ) with the
    cofactors; cond₂(Ḡ) = ‖Ḡ‖₂ ‖Ḡ⁻¹‖₂ from the largest eigenvalues of ḠᵀḠ and of adj adjᵀ
    (:func:`_lambda_max`): the accuracy of an SVD, O(ε cond), except where the two largest
    singular values of Ḡ or of Ḡ⁻¹ nearly coincide, where the trigonometric formula loses up
    to half the digits (measured: at most 4.5e-9 relative). A singular Ḡ gives u = NaN and
    cond = inf; an M that is not positive definite, NaN everywhere. Returns cond₂(Ḡ), or NaN if
    any entry of the result is not finite: one comparison checks everything.
    """
    n = M.shape[0]
    nq = x.shape[0] - n
    L = np.empty((n, n))  # M = L Lᵀ
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            result[:] = np.nan
            G[:] = np.nan
            return np.nan
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    X = np.empty((3, n))  # J M⁻¹, row r by solving L Lᵀ xᵣ = Jᵣᵀ
    z = np.empty(n)
    for r in range(3):
        for i in range(n):
            s = J[r, i]
            for k in range(i):
                s -= L[i, k] * z[k]
            z[i] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = z[i]
            for k in range(i + 1, n):
                s -= L[k, i] * X[r, k]
            X[r, i] = s / L[i, i]
    e = result[3:9]
    w = np.empty(3)
    for r in range(3):
        y_dot = 0.0
        X_Cv = 0.0
        for i in range(n):
            y_dot += J[r, i] * x[nq + i]
            X_Cv += X[r, i] * Cv[i]
        e[r] = p_WE[r, 0] - desired[r]
        e[3 + r] = y_dot - desired[3 + r]
        w[r] = desired[6 + r] - Jdot_v[r, 0] + X_Cv
        for c in range(3):
            s = 0.0
            for i in range(n):
                s += X[r, i] * B[i, c]
            G[r, c] = s
    for r in range(3):
        for c in range(6):
            w[r] -= K[r, c] * e[c]
    a, b, c = G[0, 0], G[0, 1], G[0, 2]
    d, e_, f = G[1, 0], G[1, 1], G[1, 2]
    g, h, i = G[2, 0], G[2, 1], G[2, 2]
    # Cofactors: adj(Ḡ) = Cᵀ.
    c00, c01, c02 = e_ * i - f * h, f * g - d * i, d * h - e_ * g
    c10, c11, c12 = c * h - b * i, a * i - c * g, b * g - a * h
    c20, c21, c22 = b * f - c * e_, c * d - a * f, a * e_ - b * d
    det = a * c00 + b * c01 + c * c02
    if det == 0.0:
        result[0:3] = np.nan
        result[9] = np.inf
        result[10] = 0.0
        return np.nan
    result[0] = (c00 * w[0] + c10 * w[1] + c20 * w[2]) / det
    result[1] = (c01 * w[0] + c11 * w[1] + c21 * w[2]) / det
    result[2] = (c02 * w[0] + c12 * w[1] + c22 * w[2]) / det
    norm2_G = _lambda_max(
        a * a + d * d + g * g,
        a * b + d * e_ + g * h,
        a * c + d * f + g * i,
        b * b + e_ * e_ + h * h,
        b * c + e_ * f + h * i,
        c * c + f * f + i * i,
    )
    norm2_adj = _lambda_max(
        c00 * c00 + c01 * c01 + c02 * c02,
        c00 * c10 + c01 * c11 + c02 * c12,
        c00 * c20 + c01 * c21 + c02 * c22,
        c10 * c10 + c11 * c11 + c12 * c12,
        c10 * c20 + c11 * c21 + c12 * c22,
        c20 * c20 + c21 * c21 + c22 * c22,
    )
    result[9] = math.sqrt(norm2_G * norm2_adj) / abs(det)
    result[10] = abs(det) / math.sqrt(norm2_adj)  # 1 / ‖Ḡ⁻¹‖₂
    for value in result:
        if not math.isfinite(value):
            return np.nan
    return result[9]


@numba.njit(cache=True)
def rotation_error_into(R_WE, R_WEd_rows, out) -> None:
    """out = the rotation vector θ k of R = R_WE · R_WEdᵀ (θ in [0, π]; ``R_WEd_rows`` is R_WEd
    row by row, 9 values): via the quaternion of R (Shepperd's method, the largest of the four
    diagonal forms), θ = 2 atan2(|q_v|, |q_w|), k = sign(q_w) q_v / |q_v|."""
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = (
                R_WE[i, 0] * R_WEd_rows[3 * j]
                + R_WE[i, 1] * R_WEd_rows[3 * j + 1]
                + R_WE[i, 2] * R_WEd_rows[3 * j + 2]
            )
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace >= R[0, 0] and trace >= R[1, 1] and trace >= R[2, 2]:
        w = 0.5 * math.sqrt(max(1.0 + trace, 0.0))
        x, y, z = (
            (R[2, 1] - R[1, 2]) / (4 * w),
            (R[0, 2] - R[2, 0]) / (4 * w),
            (R[1, 0] - R[0, 1]) / (4 * w),
        )
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        x = 0.5 * math.sqrt(max(1.0 + 2 * R[0, 0] - trace, 0.0))
        w, y, z = (
            (R[2, 1] - R[1, 2]) / (4 * x),
            (R[0, 1] + R[1, 0]) / (4 * x),
            (R[0, 2] + R[2, 0]) / (4 * x),
        )
    elif R[1, 1] >= R[2, 2]:
        y = 0.5 * math.sqrt(max(1.0 + 2 * R[1, 1] - trace, 0.0))
        w, x, z = (
            (R[0, 2] - R[2, 0]) / (4 * y),
            (R[0, 1] + R[1, 0]) / (4 * y),
            (R[1, 2] + R[2, 1]) / (4 * y),
        )
    else:
        z = 0.5 * math.sqrt(max(1.0 + 2 * R[2, 2] - trace, 0.0))
        w, x, y = (
            (R[1, 0] - R[0, 1]) / (4 * z),
            (R[0, 2] + R[2, 0]) / (4 * z),
            (R[1, 2] + R[2, 1]) / (4 * z),
        )
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    norm = math.sqrt(x * x + y * y + z * z)
    if norm == 0.0:
        out[0] = out[1] = out[2] = 0.0
        return
    scale = 2.0 * math.atan2(norm, w) / norm
    out[0], out[1], out[2] = scale * x, scale * y, scale * z


@numba.njit(cache=True)
def stack_desired_into(desired, index, out) -> None:
    """out[i] = desired[index[i]], 0 where index[i] < 0: the stacked [y_d; ẏ_d; ÿ_d] of the
    tasks from a desired-trajectory vector (``tasks.StackedTasks.desired_index``)."""
    for i in range(out.shape[0]):
        out[i] = desired[index[i]] if index[i] >= 0 else 0.0


#: μ of the damped least squares in the "base_rate" reference (rad/s per rad/s: J_bω is
#: dimensionless for revolute joints): beyond σ ~ μ the internal motion is not asked to cancel
#: a base rate it barely reaches.
BASE_RATE_DAMPING = 0.1


@numba.njit(cache=True)
def _cholesky(A):
    """L with A = L Lᵀ for a symmetric positive-definite A; None if A is not (numerically)."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return None
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return L


@numba.njit(cache=True)
def _forward(L, B):
    """L⁻¹ B (B: n x k), by forward substitution."""
    n, k = B.shape
    X = np.empty((n, k))
    for c in range(k):
        for i in range(n):
            s = B[i, c]
            for j in range(i):
                s -= L[i, j] * X[j, c]
            X[i, c] = s / L[i, i]
    return X


@numba.njit(cache=True)
def _solve_spd(L, B):
    """A⁻¹ B with A = L Lᵀ (B: n x k): forward, then backward substitution."""
    Z = _forward(L, B)
    n, k = B.shape
    X = np.empty((n, k))
    for c in range(k):
        for i in range(n - 1, -1, -1):
            s = Z[i, c]
            for j in range(i + 1, n):
                s -= L[j, i] * X[j, c]
            X[i, c] = s / L[i, i]
    return X


@numba.njit(cache=True)
def generalized_jacobian(M, J, B, base_v):
    """(J*, J_b): the Generalized Jacobian J* = J_m + J_base J_b (m x n) and the base's
    Jacobian J_b = -H_b⁻¹ H_bm (6 x n), from the mass matrix M, the task Jacobian J (m x nv),
    the actuation matrix B and the base's velocity indices ``base_v`` (6): J_m = J B are J's
    joint columns, J_base its base columns, H_b and H_bm the base rows of M (base columns, and
    joint columns M B). At zero momentum the base moves at v_b = J_b q̇_r and ẏ = J* q̇_r
    (Umetani and Yoshida 1989)."""
    nu = B.shape[1]
    m = J.shape[0]
    MB = M @ B
    H_b = np.empty((6, 6))
    H_bm = np.empty((6, nu))
    J_base = np.empty((m, 6))
    for i in range(6):
        for j in range(6):
            H_b[i, j] = M[base_v[i], base_v[j]]
        H_bm[i, :] = MB[base_v[i], :]
        J_base[:, i] = J[:, base_v[i]]
    J_b = -np.linalg.solve(H_b, H_bm)
    return J @ B + J_base @ J_b, J_b


@numba.njit(cache=True)
def general_law(
    x, y, desired_vector, desired_index, ki_z, J, Jdot_v, M, Cv, K, B, base_v, null_gains, result, G
) -> float:
    """Any shape n >= m: writes result = [u, e, ė, cond₂(Ḡ), σ_min(Ḡ)] and G = Ḡ (m x n), from
    the estimated state x = [q; v], the stacked outputs y (m), the desired [y_d; ẏ_d; ÿ_d] (3m:
    gathered from the desired-trajectory vector by ``desired_index``,
    :func:`stack_desired_into`, and Ki z taken off ÿ_d; ``ki_z`` zeros without an integral
    term), J (m x nv), J̇v (m), M, C v, B, K = [Kp, Kd], the base's velocity indices ``base_v``
    (6) and the null-space settings [k, base_rate (0 or 1)]:

        e = [y - y_d; J v - ẏ_d],   w = ÿ_d - K e - J̇v + J M⁻¹ C v,   Ḡ = J M⁻¹ B;
        n = m: u = Ḡ⁻¹ w;
        n > m: u = Ḡ# w + N u₀,  Ḡ# = W⁻¹Ḡᵀ(ḠW⁻¹Ḡᵀ)⁻¹,  W = BᵀM⁻¹B,  N = I - Ḡ#Ḡ,
               u₀ = -k W⁻¹ (q̇_r - q̇_ref)   (W⁻¹: the joints' effective inertia, so k is a rate).

    q̇_ref = 0 damps the internal motion. With base_rate, q̇_ref = J*⁺ẏ + N*z is the joint rate
    that gives the same task velocity with the least base angular velocity ω_b = J_bω q̇ (zero
    momentum: J_b = -H_b⁻¹H_bm, J* = J_r + J_base J_b, N* = I - J*⁺J*, z the damped least
    squares solution of J_bω N* z = -J_bω J*⁺ẏ).

    M⁻¹ through one Cholesky factor M = L Lᵀ: with [P, Q, c] = L⁻¹[Jᵀ, B, C v],
    Ḡ = PᵀQ, W = QᵀQ, J M⁻¹ C v = Pᵀc. σ from the SVD of Ḡ. Returns cond₂(Ḡ), or NaN if any
    entry of the result is not finite (M not positive definite: NaN everywhere).
    """
    nv = M.shape[0]
    nq = x.shape[0] - nv
    m, nu = J.shape[0], B.shape[1]
    v = x[nq:]
    desired = np.empty(3 * m)
    stack_desired_into(desired_vector, desired_index, desired)
    desired[2 * m :] -= ki_z  # [y_d; ẏ_d; ÿ_d - Ki z]
    L = _cholesky(M)
    if L is None:
        result[:] = np.nan
        G[:, :] = np.nan
        return np.nan
    rhs = np.empty((nv, m + nu + 1))
    rhs[:, :m] = J.T
    rhs[:, m : m + nu] = B
    rhs[:, m + nu] = Cv
    Z = _forward(L, rhs)
    P, Q = np.ascontiguousarray(Z[:, :m]), np.ascontiguousarray(Z[:, m : m + nu])
    e = result[nu : nu + 2 * m]
    e[:m] = y - desired[:m]
    e[m:] = J @ v - desired[m : 2 * m]
    w = desired[2 * m :] - K @ e - Jdot_v + P.T @ np.ascontiguousarray(Z[:, m + nu])
    G[:, :] = P.T @ Q
    if not np.isfinite(G).all():
        result[:] = np.nan
        return np.nan
    s = np.linalg.svd(G, False)[1]
    result[nu + 2 * m] = s[0] / s[m - 1] if s[m - 1] > 0.0 else np.inf
    result[nu + 2 * m + 1] = s[m - 1]
    if s[m - 1] == 0.0:
        result[:nu] = np.nan
        return np.nan
    if nu == m:
        result[:nu] = np.linalg.solve(G, w)
    else:
        L_W = _cholesky(Q.T @ Q)  # W = BᵀM⁻¹B
        if L_W is None:
            result[:] = np.nan
            return np.nan
        Y = _solve_spd(L_W, np.ascontiguousarray(G.T))  # W⁻¹Ḡᵀ
        L_S = _cholesky(G @ Y)
        if L_S is None:
            result[:] = np.nan
            return np.nan
        G_sharp = _solve_spd(L_S, np.ascontiguousarray(Y.T)).T  # W⁻¹Ḡᵀ(ḠW⁻¹Ḡᵀ)⁻¹
        qd = B.T @ v
        qd_ref = np.zeros(nu)
        if null_gains[1] > 0.0:
            J_star, J_b = generalized_jacobian(M, J, B, base_v)
            pinv = np.linalg.pinv(J_star)
            N_star = np.eye(nu) - pinv @ J_star
            qd_task = pinv @ (J_star @ qd)
            J_bw = np.ascontiguousarray(J_b[:3])
            A = J_bw @ N_star
            mu2 = BASE_RATE_DAMPING * BASE_RATE_DAMPING
            z = A.T @ np.linalg.solve(A @ A.T + mu2 * np.eye(3), -(J_bw @ qd_task))
            qd_ref = qd_task + N_star @ z
        u0 = -null_gains[0] * _solve_spd(L_W, (qd - qd_ref).reshape(nu, 1))[:, 0]
        task = G_sharp @ w
        result[:nu] = task + u0 - G_sharp @ (G @ u0)  # Ḡ#w + (I - Ḡ#Ḡ) u₀
    for value in result:
        if not math.isfinite(value):
            return np.nan
    return result[nu + 2 * m]
