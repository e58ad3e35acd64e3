"""The desired paths (section 7's circle in any plane, a pose task's orientation), the orientation
error, and the reach check."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RollPitchYaw, RotationMatrix

from ffsat_drake.plant import make_satellite_plant
from ffsat_drake.tasks import rotation_error, rotation_vector
from ffsat_drake.trajectory import (
    CircleTrajectorySource,
    OrientationTrajectorySource,
    UnreachableTrajectoryError,
    arm_reach,
    check_reachable,
    circle_basis,
)

PAPER = dict(radius=0.5, omega=0.03 * np.pi, center=[2.3, 0.1, 0.0], normal=[0.0, 0.0, 1.0])


def test_circle_and_its_derivatives():
    source = CircleTrajectorySource(**PAPER)
    t = np.linspace(0, 100, 401)
    out = source.evaluate(t)
    # Section 7: x = r cos ωt + d_x, y = r sin ωt + d_y, z = 0.
    np.testing.assert_allclose(
        out[:, 0], 0.5 * np.cos(0.03 * np.pi * t) + 2.3, rtol=1e-14, atol=1e-15
    )
    np.testing.assert_allclose(
        out[:, 1], 0.5 * np.sin(0.03 * np.pi * t) + 0.1, rtol=1e-14, atol=1e-15
    )
    np.testing.assert_array_equal(out[:, [2, 5, 8]], 0.0)
    # Derivatives against a 4th-order central difference of the position (truncation ~h^4 r ω^5
    # ~ 1e-14 at h = 1e-2; round-off ~ 1e-16 / h ~ 1e-14): 1e-10 is far above both.
    h = 1e-2
    y = [source.evaluate(t + k * h)[:, :3] for k in (-2, -1, 0, 1, 2)]
    ydot = (y[0] - 8 * y[1] + 8 * y[3] - y[4]) / (12 * h)
    yddot = (-y[0] + 16 * y[1] - 30 * y[2] + 16 * y[3] - y[4]) / (12 * h * h)
    np.testing.assert_allclose(out[:, 3:6], ydot, rtol=0, atol=2e-12)
    np.testing.assert_allclose(out[:, 6:9], yddot, rtol=0, atol=1e-9)


def test_port_equals_evaluate():
    """The C++ port (Drake's Sine) and the numpy evaluate() compute the same expressions; their
    sines may differ in the last bit, so they agree to a few ulps of the largest entry (the
    2.8 m position: ulp 4.4e-16)."""
    source = CircleTrajectorySource(**PAPER)
    context = source.CreateDefaultContext()
    for t in np.linspace(0, 250, 97):
        context.SetTime(t)
        np.testing.assert_allclose(
            source.get_output_port().Eval(context), source.evaluate(t), rtol=0, atol=2e-15
        )
    assert source.period == pytest.approx(2 / 0.03)


def test_reach_check():
    plant = make_satellite_plant()
    context = plant.CreateDefaultContext()
    p_WJ1, reach = arm_reach(plant, context, "end_effector")
    np.testing.assert_allclose(p_WJ1, [0.2, 0.2, 0.25])  # Table 2: (a, b, c)
    assert reach == pytest.approx(3.0)  # three 1 m links
    check_reachable(
        plant, context, CircleTrajectorySource(**PAPER), margin=0.05, frame_name="end_effector"
    )
    # The paper's path comes within 2.62 m of the mount; a circle of radius 0.9 m reaches
    # 3.02 m, beyond the 3 m arm.
    far = CircleTrajectorySource(radius=0.9, omega=0.1, center=[2.3, 0.1, 0.0], normal=[0, 0, 1])
    with pytest.raises(
        UnreachableTrajectoryError,
        match=r"^the desired path of 'end_effector' reaches 3\.0\d* m .* reach 3\.000 m",
    ):
        check_reachable(plant, context, far, margin=0.05, frame_name="end_effector")


def test_tilted_circle_lies_in_its_plane_with_its_derivatives():
    """Any normal: |y_d - c| = r in the plane normal to n, (u, w, n) right-handed, the paper's
    u = X for n = Z; ẏ_d, ÿ_d against central differences (as above)."""
    normal = np.array([1.0, -2.0, 0.5])
    n = normal / np.linalg.norm(normal)
    u, w = circle_basis(normal)
    np.testing.assert_allclose([u @ n, w @ n, u @ w], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.cross(u, w), n, atol=1e-15)
    X_in_plane = np.array([1.0, 0, 0]) - n[0] * n  # world X projected onto the plane
    np.testing.assert_allclose(u, X_in_plane / np.linalg.norm(X_in_plane), atol=1e-15)
    np.testing.assert_array_equal(np.array(circle_basis([0, 0, 1])), [[1, 0, 0], [0, 1, 0]])
    source = CircleTrajectorySource(radius=0.3, omega=-0.2, center=[1.0, 2.0, 3.0], normal=normal)
    t = np.linspace(0, 40, 201)
    out = source.evaluate(t)
    offset = out[:, :3] - [1.0, 2.0, 3.0]
    np.testing.assert_allclose(offset @ n, 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(offset, axis=1), 0.3, rtol=1e-14)
    np.testing.assert_allclose(offset[0], 0.3 * u, atol=1e-15)  # y_d(0) = c + r u
    h = 1e-2
    y = [source.evaluate(t + k * h)[:, :3] for k in (-2, -1, 0, 1, 2)]
    np.testing.assert_allclose(out[:, 3:6], (y[0] - 8 * y[1] + 8 * y[3] - y[4]) / (12 * h),
                               rtol=0, atol=2e-12)  # fmt: skip
    context = source.CreateDefaultContext()
    context.SetTime(7.0)
    np.testing.assert_allclose(source.get_output_port().Eval(context), source.evaluate(7.0),
                               rtol=0, atol=4e-15)  # fmt: skip


def test_orientation_source_against_drakes_rotation():
    """R_WEd(t) = Rot(k, ρt) R0 from Drake's AngleAxis, its port (Drake's Sine) and evaluate()
    alike; ω_d = ρk, α_d = 0; and ρ = 0 holds R0."""
    R0 = RotationMatrix(RollPitchYaw(0.3, -0.7, 1.9))
    axis, rate = np.array([0.2, 0.9, -0.4]), 0.35
    source = OrientationTrajectorySource(R_WE0=R0.matrix(), rate=rate, axis=axis)
    k = axis / np.linalg.norm(axis)
    context = source.CreateDefaultContext()
    for t in (0.0, 1.3, 9.0, 40.0):
        expected = (RotationMatrix(AngleAxis(rate * t, k)) @ R0).matrix()
        context.SetTime(t)
        port = source.get_output_port().Eval(context)
        for out in (port, source.evaluate(t)):
            np.testing.assert_allclose(out[:9].reshape(3, 3), expected, rtol=0, atol=4e-15)
            np.testing.assert_allclose(out[9:12], rate * k, rtol=0, atol=1e-16)
            np.testing.assert_array_equal(out[12:], 0.0)
    held = OrientationTrajectorySource(R_WE0=R0.matrix(), rate=0.0, axis=[0.0, 0.0, 1.0])
    context = held.CreateDefaultContext()
    context.SetTime(50.0)
    for out in (held.get_output_port().Eval(context), held.evaluate(50.0)):  # the port too
        np.testing.assert_array_equal(out[:9], R0.matrix().ravel())
        np.testing.assert_array_equal(out[9:], 0.0)


def test_rotation_error_against_drakes_angle_axis():
    """e_R of R_WE = Rot(k, θ) R_WEd is θ k, for θ up to π (Shepperd's quaternion, every branch)."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for i in range(500):
        k = rng.normal(size=3)
        k /= np.linalg.norm(k)
        theta = np.pi - 1e-7 if i % 50 == 0 else rng.uniform(0, np.pi - 1e-3)
        R_d = RotationMatrix(RollPitchYaw(rng.uniform(-3, 3, 3)))
        R = RotationMatrix(AngleAxis(theta, k)) @ R_d
        worst = max(worst, np.abs(rotation_error(R.matrix(), R_d.matrix()) - theta * k).max())
    assert worst < 2e-15 * 50  # the near-π cases lose ~1 digit per decade of π - θ
    np.testing.assert_array_equal(rotation_vector(np.eye(3)), 0.0)
