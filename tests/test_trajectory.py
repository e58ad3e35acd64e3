"""The desired path of section 7 and the reach check."""

import numpy as np
import pytest

from ffsat_drake.plant import make_satellite_plant
from ffsat_drake.trajectory import (
    CircleTrajectorySource,
    UnreachableTrajectoryError,
    arm_reach,
    check_reachable,
)

PAPER = dict(radius=0.5, omega=0.03 * np.pi, center=[2.3, 0.1, 0.0])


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
    far = CircleTrajectorySource(radius=0.9, omega=0.1, center=[2.3, 0.1, 0.0])
    with pytest.raises(
        UnreachableTrajectoryError,
        match=r"^the desired path of 'end_effector' reaches 3\.0\d* m .* reach 3\.000 m",
    ):
        check_reachable(plant, context, far, margin=0.05, frame_name="end_effector")
