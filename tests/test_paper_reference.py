"""Self-tests of the numpy-only paper reference model (tests/paper_reference.py).

Each check is derived independently of the code path it tests where possible: hand-derived
kinematics, Cauchy-integral derivatives, Lagrange's equations, momentum conservation and
classical rigid-body formulas.
"""

from __future__ import annotations

import math

import numpy as np
import paper_reference as pr
import pytest

H = pr.COMPLEX_STEP


def random_state(rng):
    """Random (q, qdot) away from the XYZ Euler singularity (|beta| < 1.2)."""
    q = np.concatenate(
        [
            rng.uniform(-1.0, 1.0, 3),
            [rng.uniform(-np.pi, np.pi), rng.uniform(-1.2, 1.2), rng.uniform(-np.pi, np.pi)],
            rng.uniform(-np.pi, np.pi, 3),
        ]
    )
    return q, rng.uniform(-1.0, 1.0, 9)


def nonsingular_state(rng):
    """Random state with the arm bent (q2, q3 away from 0 and pi) so Gbar is well posed."""
    q, qdot = random_state(rng)
    q[7] = rng.uniform(0.4, np.pi - 0.4) * rng.choice([-1, 1])
    q[8] = rng.uniform(0.4, np.pi - 0.4) * rng.choice([-1, 1])
    return q, qdot


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def cauchy_derivatives(func, n_max=2, radius=0.5, n_points=32):
    """Taylor derivatives g^(n)(0), n = 0..n_max, of an entire g via the Cauchy integral.

    Trapezoidal rule on |z| = radius converges geometrically; no finite differences.
    """
    z = radius * np.exp(2j * np.pi * np.arange(n_points) / n_points)
    vals = np.array([func(zz) for zz in z])
    out = []
    for n in range(n_max + 1):
        coef = np.tensordot(z ** (-n), vals, axes=(0, 0)) / n_points
        out.append(math.factorial(n) * coef.real)
    return out


# ----------------------------------------------------------------------------------------
# Elementary transforms and chain
# ----------------------------------------------------------------------------------------


def test_elementary_transforms():
    np.testing.assert_allclose(
        pr.Rot("Z", np.pi / 2) @ [1, 0, 0, 1], [0, 1, 0, 1], rtol=1e-14, atol=1e-15
    )
    np.testing.assert_allclose(
        pr.Rot("X", np.pi / 2) @ [0, 1, 0, 1], [0, 0, 1, 1], rtol=1e-14, atol=1e-15
    )
    np.testing.assert_allclose(
        pr.Rot("Y", np.pi / 2) @ [0, 0, 1, 1], [1, 0, 0, 1], rtol=1e-14, atol=1e-15
    )
    np.testing.assert_allclose(pr.Trans("Y", 0.7) @ [1, 2, 3, 1], [1, 2.7, 3, 1])
    for axis in "XYZ":
        r = pr.Rot(axis, 0.83)[:3, :3]
        np.testing.assert_allclose(r @ r.T, np.eye(3), rtol=1e-14, atol=1e-15)
        assert np.linalg.det(r) == pytest.approx(1.0)
        # complex-safe: complex step reproduces the closed-form derivatives
        np.testing.assert_allclose(
            pr.Rot(axis, 0.83 + 1j * H).imag / H, pr.dRot(axis, 0.83), rtol=1e-14, atol=1e-15
        )
        np.testing.assert_allclose(
            pr.Trans(axis, 0.3 + 1j * H).imag / H, pr.dTrans(axis, 0.3), rtol=1e-14, atol=1e-15
        )


def test_end_effector_hand_derived():
    # q = 0: mount at (a, b, c), then three links of length 1 along X_0.
    np.testing.assert_allclose(pr.end_effector_position(np.zeros(9)), [3.2, 0.2, 0.25])
    # q2 = pi/2: link 2 along Y_0 to (1.2, 1.2, 0.25); Rot(X, pi/2) makes the joint-3 axis
    # X_0; q3 = 0 would continue along Y_0, q3 = pi/2 turns link 3 to +Z_0.
    q = np.zeros(9)
    q[7] = np.pi / 2
    np.testing.assert_allclose(
        pr.end_effector_position(q), [1.2, 2.2, 0.25], rtol=1e-14, atol=1e-15
    )
    q[8] = np.pi / 2
    np.testing.assert_allclose(
        pr.end_effector_position(q), [1.2, 1.2, 1.25], rtol=1e-14, atol=1e-15
    )
    # base at (1, 2, 3) yawed by gamma = pi/2: k = p + Rz(pi/2) (3.2, 0.2, 0.25)
    q = np.zeros(9)
    q[:3] = [1.0, 2.0, 3.0]
    q[5] = np.pi / 2
    np.testing.assert_allclose(
        pr.end_effector_position(q), [0.8, 5.2, 3.25], rtol=1e-14, atol=1e-14
    )
    # link frames at q = 0
    a = pr.body_transforms(np.zeros(9))
    np.testing.assert_allclose(a[1][:3, 3], [1.2, 0.2, 0.25])
    np.testing.assert_allclose(a[2][:3, :3], pr.Rot("X", np.pi / 2)[:3, :3], rtol=1e-14, atol=1e-15)


def test_transform_jacobians_match_complex_step():
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, _ = random_state(rng)
        da = pr.transform_jacobians(q)
        for j in range(9):
            e = np.zeros(9)
            e[j] = 1.0
            cs = pr.body_transforms(q + 1j * H * e).imag / H
            np.testing.assert_allclose(da[:, j], cs, rtol=0, atol=2e-14)


def test_jacobian_and_bias_via_cauchy_integral():
    """J v and P = v^T (d2k/dq2) v against derivatives of s -> k(q + s v) (Cauchy)."""
    rng = np.random.default_rng(2)
    for _ in range(4):
        q, qdot = random_state(rng)
        g0, g1, g2 = cauchy_derivatives(
            lambda s, q=q, qdot=qdot: pr.body_transforms(q + s * qdot)[3, :3, 3]
        )
        np.testing.assert_allclose(g0, pr.end_effector_position(q), rtol=0, atol=2e-14)
        np.testing.assert_allclose(g1, pr.end_effector_jacobian(q) @ qdot, rtol=0, atol=2e-14)
        np.testing.assert_allclose(
            g2, pr.end_effector_bias_acceleration(q, qdot), rtol=0, atol=2e-14
        )


def test_jacobian_and_bias_hand_derived_at_zero():
    q = np.zeros(9)
    jac = pr.end_effector_jacobian(q)
    np.testing.assert_allclose(jac[:, :3], np.eye(3), rtol=1e-14, atol=1e-15)  # base translation
    # joint 1 (axis Z_0 through (0.2, 0.2)): EE lever arm (3, 0, 0) -> velocity (0, 3, 0)
    np.testing.assert_allclose(jac[:, 6], [0.0, 3.0, 0.0], rtol=1e-14, atol=1e-15)
    # spinning joint 1 alone at rate w: centripetal acceleration -w^2 (3, 0, 0)
    qdot = np.zeros(9)
    qdot[6] = 0.7
    np.testing.assert_allclose(
        pr.end_effector_bias_acceleration(q, qdot), [-3.0 * 0.49, 0.0, 0.0], rtol=0, atol=1e-14
    )
    # pure base translation: k is affine in (x, y, z), so P = 0
    qdot = np.array([0.3, -0.2, 0.5, 0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(pr.end_effector_bias_acceleration(q, qdot), 0.0, atol=1e-15)


# ----------------------------------------------------------------------------------------
# Inertia, energy, Coriolis
# ----------------------------------------------------------------------------------------


def test_pseudoinertias():
    rod = pr.pseudoinertia_rod(2.0, 3.0)
    # integral over x in [-l, 0] of (x, 1)(x, 1)^T (m/l) dx, by 2-point Gauss (exact)
    xg = -1.5 + 1.5 * np.array([-1, 1]) / np.sqrt(3)
    ref = sum(np.outer([x, 0, 0, 1], [x, 0, 0, 1]) for x in xg) * 2.0 / 2
    np.testing.assert_allclose(rod, ref, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(np.diag(pr.pseudoinertias()[0]), [35 / 48] * 3 + [35])


def test_mass_matrix_symmetric_positive_definite():
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, _ = random_state(rng)
        m = pr.mass_matrix(q)
        np.testing.assert_allclose(m, m.T, rtol=0, atol=1e-13)
        assert np.linalg.eigvalsh(m).min() > 1e-3
        np.testing.assert_allclose(m[:3, :3], 38.0 * np.eye(3), rtol=0, atol=1e-13)
        # only link 3 moves with q3, rotating about its proximal end: m3 l3^2 / 3
        assert m[8, 8] == pytest.approx(1.0 / 3.0, abs=1e-14)


def test_kinetic_energy_trace_formula():
    """1/2 qdot^T M qdot == 1/2 sum tr(Adot J Adot^T) with Adot by complex step on A."""
    rng = np.random.default_rng(4)
    for _ in range(10):
        q, qdot = random_state(rng)
        adot = pr.body_transforms(q + 1j * H * qdot).imag / H
        e_trace = pr.kinetic_energy_from_rates(adot)
        e_m = 0.5 * qdot @ pr.mass_matrix(q) @ qdot
        assert e_m == pytest.approx(e_trace, rel=2e-14)
        assert pr.kinetic_energy(q, qdot) == pytest.approx(e_trace, rel=1e-14)


def test_mdot_minus_2c_skew_symmetric():
    rng = np.random.default_rng(5)
    for _ in range(8):
        q, qdot = random_state(rng)
        mdot = np.einsum("kij,k->ij", pr.mass_matrix_derivatives(q), qdot)
        n = mdot - 2.0 * pr.coriolis_matrix(q, qdot)
        np.testing.assert_allclose(n, -n.T, rtol=0, atol=5e-14)
        assert np.abs(n).max() > 1e-3  # non-trivial


def test_mass_matrix_derivatives_via_cauchy_integral():
    rng = np.random.default_rng(6)
    q, qdot = random_state(rng)
    _, g1 = cauchy_derivatives(
        lambda s: pr._mass_matrix_batched(q + s * qdot, pr.DEFAULT_PARAMS), n_max=1
    )
    mdot = np.einsum("kij,k->ij", pr.mass_matrix_derivatives(q), qdot)
    np.testing.assert_allclose(mdot, g1, rtol=0, atol=1e-13)


def test_coriolis_matches_lagrange_equations():
    """C qdot == Mdot qdot - 1/2 [qdot^T dM/dq_i qdot]_i (Euler-Lagrange, no potential)."""
    rng = np.random.default_rng(7)
    for _ in range(8):
        q, qdot = random_state(rng)
        dm = pr.mass_matrix_derivatives(q)
        mdot = np.einsum("kij,k->ij", dm, qdot)
        lagrange = mdot @ qdot - 0.5 * np.einsum("ijk,j,k->i", dm, qdot, qdot)
        np.testing.assert_allclose(pr.coriolis_matrix(q, qdot) @ qdot, lagrange, rtol=0, atol=5e-14)


def test_base_inertia_closed_form_with_massless_arm():
    """Massless arm: M[3:6,3:6] = E^T R I_b R^T E (box inertia through Euler-rate kinematics)."""
    p = pr.PaperParams(m1=0.0, m2=0.0, m3=0.0, w=0.4, h=0.7, d=0.9)
    i_b = p.m_b / 12 * np.diag([p.w**2 + p.h**2, p.d**2 + p.h**2, p.d**2 + p.w**2])
    rng = np.random.default_rng(8)
    for _ in range(5):
        q, _ = random_state(rng)
        m = pr.mass_matrix(q, p)
        rot = pr.rotation_from_euler_xyz(*q[3:6])
        emat = pr.euler_rate_matrix(q[3], q[4])
        np.testing.assert_allclose(
            m[3:6, 3:6], emat.T @ rot @ i_b @ rot.T @ emat, rtol=0, atol=2e-14
        )
        np.testing.assert_allclose(m[:3, :3], p.m_b * np.eye(3), rtol=0, atol=1e-13)
        np.testing.assert_allclose(m[:3, 3:], 0.0, atol=1e-13)
        np.testing.assert_allclose(m[6:, :], 0.0, atol=1e-13)


# ----------------------------------------------------------------------------------------
# Drake state mapping
# ----------------------------------------------------------------------------------------


def random_rotation(rng):
    quat = rng.normal(size=4)
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_paper_coordinates_round_trip():
    rng = np.random.default_rng(9)
    for _ in range(20):
        rot = random_rotation(rng)
        p, w, v = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        q_r, v_r = rng.uniform(-3, 3, 3), rng.normal(size=3)
        q, qdot = pr.paper_coordinates(p, rot, w, v, q_r, v_r)
        assert abs(q[3]) <= np.pi and abs(q[4]) <= np.pi / 2 and abs(q[5]) <= np.pi
        np.testing.assert_allclose(pr.A0b(q)[:3, :3], rot, rtol=0, atol=1e-14)
        back = pr.drake_coordinates(q, qdot)
        for got, want in zip(back, (p, rot, w, v, q_r, v_r), strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=2e-14)
        # Euler rates reproduce w: Rdot R^T = skew(w_W), Rdot by complex step
        rdot = pr.rotation_from_euler_xyz(*(q[3:6] + 1j * H * qdot[3:6])).imag / H
        np.testing.assert_allclose(rdot @ rot.T, skew(w), rtol=0, atol=5e-14)
    with pytest.raises(ValueError):
        pr.paper_coordinates(
            np.zeros(3),
            pr.Rot("Y", np.pi / 2)[:3, :3],
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
        )


# ----------------------------------------------------------------------------------------
# Dynamics, decoupling, momenta
# ----------------------------------------------------------------------------------------


def test_decoupling_torque_gives_commanded_acceleration():
    rng = np.random.default_rng(10)
    for _ in range(10):
        q, qdot = nonsingular_state(rng)
        v = rng.normal(size=3)
        u, gbar = pr.decoupling_torque(q, qdot, v)
        assert np.linalg.cond(gbar) < 1e4
        qddot = pr.forward_dynamics(q, qdot, u)
        ydd = pr.end_effector_jacobian(q) @ qddot + pr.end_effector_bias_acceleration(q, qdot)
        np.testing.assert_allclose(ydd, v, rtol=0, atol=5e-13)
        g = pr.end_effector_jacobian(q) @ np.linalg.inv(pr.mass_matrix(q))
        np.testing.assert_allclose(gbar, g[:, 6:], rtol=0, atol=2e-14)
        # eq. (20): the base rows carry no input
        resid = pr.mass_matrix(q) @ qddot + pr.coriolis_matrix(q, qdot) @ qdot
        np.testing.assert_allclose(resid, np.concatenate([np.zeros(6), u]), rtol=0, atol=2e-12)


def test_linear_momentum_equals_first_rows_of_m_qdot():
    rng = np.random.default_rng(11)
    for _ in range(10):
        q, qdot = random_state(rng)
        lin = pr.linear_momentum(q, qdot)
        np.testing.assert_allclose(lin, pr.mass_matrix(q)[:3] @ qdot, rtol=0, atol=2e-13)
        # = total mass times COM velocity (COM rate by complex step)
        vcom = pr.center_of_mass(q + 1j * H * qdot).imag / H
        np.testing.assert_allclose(lin, 38.0 * vcom, rtol=0, atol=1e-12)


def test_center_of_mass_at_zero():
    # rods' COMs at x = 0.7, 1.7, 2.7 (y = 0.2, z = 0.25), base at origin, total mass 38
    want = np.array([(0.7 + 1.7 + 2.7), 3 * 0.2, 3 * 0.25]) / 38.0
    np.testing.assert_allclose(pr.center_of_mass(np.zeros(9)), want, rtol=0, atol=1e-15)


def test_angular_momentum_against_rigid_body_quadrature():
    """Base: R I_b R^T w + m (p - c) x v; rods: exact 2-point Gauss along each rod."""
    p = pr.DEFAULT_PARAMS
    i_b = p.m_b / 12 * np.diag([p.w**2 + p.h**2, p.d**2 + p.h**2, p.d**2 + p.w**2])
    xg = np.array([-1.0, 1.0]) / np.sqrt(3)
    rng = np.random.default_rng(12)
    for _ in range(10):
        q, qdot = random_state(rng)
        com = pr.center_of_mass(q)
        pos, rot, w, v, _, _ = pr.drake_coordinates(q, qdot)
        ref = rot @ i_b @ rot.T @ w + p.m_b * np.cross(pos - com, v)
        a = pr.body_transforms(q)
        adot = pr.body_transforms(q + 1j * H * qdot).imag / H
        for i, (m, length) in enumerate(zip(p.link_masses, p.link_lengths, strict=True), start=1):
            for s in -length / 2 + length / 2 * xg:
                r = np.array([s, 0.0, 0.0, 1.0])
                ref = ref + (m / 2) * np.cross((a[i] @ r)[:3] - com, (adot[i] @ r)[:3])
        np.testing.assert_allclose(pr.angular_momentum_about_com(q, qdot), ref, rtol=0, atol=2e-13)


def test_momenta_conserved_and_power_balance_under_forward_dynamics():
    """d/dt of L and H_com vanish and dE/dt = qdot_r . u, for arbitrary joint torques.

    Time derivatives by complex step along the flow direction (qdot, qddot).
    """
    rng = np.random.default_rng(13)
    for _ in range(8):
        q, qdot = random_state(rng)
        u = rng.normal(size=3)
        qddot = pr.forward_dynamics(q, qdot, u)
        qc, vc = q + 1j * H * qdot, qdot + 1j * H * qddot
        dlin = pr.linear_momentum(qc, vc).imag / H
        dang = pr.angular_momentum_about_com(qc, vc).imag / H
        dkin = pr.kinetic_energy_from_rates(pr.transform_rates(qc, vc)).imag / H
        np.testing.assert_allclose(dlin, 0.0, rtol=0, atol=5e-14)
        np.testing.assert_allclose(dang, 0.0, rtol=0, atol=2e-13)
        assert dkin == pytest.approx(qdot[6:] @ u, abs=1e-13)
        assert np.abs(pr.angular_momentum_about_com(q, qdot)).max() > 1e-2


def test_closed_loop_rk4_follows_linear_error_dynamics():
    """Decoupling + PD (eq. 39, Kp = 10, Kd = 50) integrated with RK4 on the paper model.

    The output error must obey e'' + Kd e' + Kp e = 0 (eq. 38), momenta stay constant.
    """
    kp, kd, omega, radius = 10.0, 50.0, 0.03 * np.pi, 0.5
    q0 = np.array([0.1, -0.2, 0.05, 0.1, -0.2, 0.3, 0.3, 1.2, 0.9])
    qdot0 = np.array([0.01, 0.0, -0.02, 0.01, 0.02, 0.0, 0.1, -0.1, 0.05])
    # paper's circle, centred so that y_d(0) is 2 cm away from k(q0)
    centre = pr.end_effector_position(q0) + np.array([0.02, -0.01, 0.015]) - [radius, 0, 0]

    def desired(t):
        ph = omega * t
        yd = centre + radius * np.array([np.cos(ph), np.sin(ph), 0.0])
        ydd = radius * omega * np.array([-np.sin(ph), np.cos(ph), 0.0])
        yddd = -radius * omega**2 * np.array([np.cos(ph), np.sin(ph), 0.0])
        return yd, ydd, yddd

    def controller(t, q, qdot):
        yd, yd_dot, yd_ddot = desired(t)
        e = pr.end_effector_position(q) - yd
        e_dot = pr.end_effector_jacobian(q) @ qdot - yd_dot
        return pr.decoupling_torque(q, qdot, yd_ddot - kd * e_dot - kp * e)[0]

    def error(t, q, qdot):
        yd, yd_dot, _ = desired(t)
        return pr.end_effector_position(q) - yd, pr.end_effector_jacobian(q) @ qdot - yd_dot

    e0, edot0 = error(0.0, q0, qdot0)
    lam1 = (-kd + np.sqrt(kd**2 - 4 * kp)) / 2
    lam2 = (-kd - np.sqrt(kd**2 - 4 * kp)) / 2
    c1 = (edot0 - lam2 * e0) / (lam1 - lam2)
    c2 = e0 - c1

    lin0, ang0 = pr.linear_momentum(q0, qdot0), pr.angular_momentum_about_com(q0, qdot0)
    q, qdot, t, dt = q0, qdot0, 0.0, 0.005
    for _ in range(60):
        q, qdot = pr.rk4_step(t, q, qdot, dt, controller)
        t += dt
    e, edot = error(t, q, qdot)
    assert np.abs(e0).max() > 1e-2 and np.abs(e).max() > 1e-3  # a non-trivial transient
    e_ref = c1 * np.exp(lam1 * t) + c2 * np.exp(lam2 * t)
    edot_ref = lam1 * c1 * np.exp(lam1 * t) + lam2 * c2 * np.exp(lam2 * t)
    np.testing.assert_allclose(e, e_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(edot, edot_ref, rtol=0, atol=2e-10)
    # conserved up to RK4 truncation (O(dt^4), ~1e-8 here)
    np.testing.assert_allclose(pr.linear_momentum(q, qdot), lin0, rtol=0, atol=1e-7)
    np.testing.assert_allclose(pr.angular_momentum_about_com(q, qdot), ang0, rtol=0, atol=1e-7)
