"""The desired end-effector path of section 7, and the reach check done before simulating."""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from ffsat_drake.plant import JOINT_NAMES, end_effector_frame


class CircleTrajectorySource(LeafSystem):
    """The circle y_d(t) = c + r (cos ωt, sin ωt, 0) with its first and second derivatives,
    analytically (section 7: r = 0.5 m, ω = 0.03π rad/s, c = (2.3, 0.1, 0) m).

    .. pydrake_system::

        name: CircleTrajectorySource
        output_ports:
        - desired_trajectory

    ``desired_trajectory`` is (y_d, ẏ_d, ÿ_d), 9 values in world [m, m/s, m/s²].
    """

    def __init__(self, *, radius: float, omega: float, center):
        super().__init__()
        self._radius = float(radius)
        self._omega = float(omega)
        self._center = np.asarray(center, dtype=float).reshape(3)
        self._center_tuple = tuple(self._center.tolist())
        self._output = self.DeclareVectorOutputPort(
            "desired_trajectory",
            9,
            self._calc_desired_trajectory,
            prerequisites_of_calc={self.time_ticket()},
        )

    @property
    def period(self) -> float:
        """The time of one lap, 2π/|ω| (infinite for ω = 0)."""
        return 2 * np.pi / abs(self._omega) if self._omega else np.inf

    def evaluate(self, t: float | np.ndarray) -> np.ndarray:
        """(y_d, ẏ_d, ÿ_d) at time(s) ``t``: shape (9,), or (len(t), 9) for an array."""
        r, w = self._radius, self._omega
        phase = w * np.atleast_1d(np.asarray(t, dtype=float))
        cos_sin_0 = np.column_stack([np.cos(phase), np.sin(phase), np.zeros_like(phase)])
        sin_cos_0 = np.column_stack([-np.sin(phase), np.cos(phase), np.zeros_like(phase)])
        out = np.hstack([self._center + r * cos_sin_0, r * w * sin_cos_0, -r * w * w * cos_sin_0])
        return out[0] if np.ndim(t) == 0 else out

    def _calc_desired_trajectory(self, context: Context, output: BasicVector) -> None:
        # The scalar form of evaluate() (same expressions, so the same bits): this runs at every
        # control tick. Assigning a tuple into the output's own array is twice as fast as
        # SetFromVector (no temporary vector).
        r, w = self._radius, self._omega
        phase = w * context.get_time()
        c, s = math.cos(phase), math.sin(phase)
        cx, cy, cz = self._center_tuple
        output.get_mutable_value()[:] = (
            cx + r * c,
            cy + r * s,
            cz,
            -r * w * s,
            r * w * c,
            0.0,
            -r * w * w * c,
            -r * w * w * s,
            0.0,
        )


class UnreachableTrajectoryError(ValueError):
    """The desired path leaves the arm's reach from its mount."""


def arm_reach(plant: MultibodyPlant, context: Context) -> tuple[np.ndarray, float]:
    """The arm's mount point p_WJ1 (joint 1's origin) and its reach: the summed distances
    joint1 → joint2 → joint3 → end effector, read from the model."""
    points = [
        plant.GetJointByName(name).frame_on_child().CalcPoseInWorld(context).translation()
        for name in JOINT_NAMES
    ]
    points.append(end_effector_frame(plant).CalcPoseInWorld(context).translation())
    reach = sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:], strict=True))
    return points[0], float(reach)


def check_reachable(
    plant: MultibodyPlant,
    context: Context,
    source: CircleTrajectorySource,
    *,
    margin: float,
    num_points: int = 360,
) -> None:
    """Raises UnreachableTrajectoryError unless every point of one lap of the path lies within
    ``reach - margin`` of the arm's mount at the pose in ``context`` (the initial one).

    Necessary, not sufficient: the base moves as the arm does, and a reachable point can still
    need a singular configuration; the controller's singularity guard covers the rest.
    """
    p_WJ1, reach = arm_reach(plant, context)
    lap = source.period if np.isfinite(source.period) else 1.0
    y_d = source.evaluate(np.linspace(0.0, lap, num_points))[:, :3]
    distance = np.linalg.norm(y_d - p_WJ1, axis=1)
    worst = int(np.argmax(distance))
    if distance[worst] > reach - margin:
        raise UnreachableTrajectoryError(
            f"the desired path reaches {distance[worst]:.3f} m from the arm's mount at "
            f"{np.round(p_WJ1, 3).tolist()} (at y_d = {np.round(y_d[worst], 3).tolist()} m), "
            f"beyond its reach {reach:.3f} m minus the margin {margin:.3f} m"
        )
