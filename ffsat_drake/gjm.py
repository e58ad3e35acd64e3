"""The Generalized Jacobian Matrix of a free-floating robot (Umetani and Yoshida 1989; SpaceDyn's
``calc_gj``): the end-effector velocity from the joint rates alone, when the base moves as the
joints push it and the system's momentum is zero.

The base rows of the mass matrix, H_b v_b + H_bm q̇_r = h_b, are the momentum conjugate to the
base's velocity (angular momentum about the base's origin and linear momentum, world frame). With
the task velocity ẏ = J_base v_b + J_m q̇_r (``tasks.jacobian_rows_into``):

    v_b = J_b q̇_r + H_b⁻¹ h_b,   J_b = -H_b⁻¹ H_bm,
    ẏ = J* q̇_r + J_base H_b⁻¹ h_b,   J* = J_m + J_base J_b.

The second term is what a non-zero momentum adds (:meth:`GeneralizedJacobian.momentum_velocity`);
it is zero in the paper's setting (the robot starts at rest). J* relates to the decoupling
controller's Ḡ = J M⁻¹ B by Ḡ = J* H*⁻¹, H* = H_m - H_bmᵀ H_b⁻¹ H_bm (the joints' inertia with the
base free): the two are singular together (a dynamic singularity, Papadopoulos and Dubowsky 1991).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context

from ffsat_drake.decoupling_law import generalized_jacobian
from ffsat_drake.plant import base_velocity_indices, check_plant, joint_velocity_indices
from ffsat_drake.tasks import PAPER_TASKS, Task, jacobian_rows_into, num_outputs


class GeneralizedJacobian:
    """J*, J_b and the momentum term of ``plant`` for ``tasks`` (stacked in order, as the
    controllers stack them), at the state of a plant context."""

    def __init__(self, plant: MultibodyPlant, tasks: Sequence[Task] = PAPER_TASKS):
        self._plant = check_plant(plant)
        self._frames = [(plant.GetFrameByName(t.frame), t.kind, t.size) for t in tasks]
        self._m = num_outputs(tasks)
        self._B = plant.MakeActuationMatrix()
        self._base_v = base_velocity_indices(plant)
        self._joint_v = joint_velocity_indices(plant)

    def task_jacobian(self, context: Context) -> np.ndarray:
        """J (m x nv): ẏ = J v, in Drake's generalized velocities."""
        J = np.empty((self._m, self._plant.num_velocities()))
        row = 0
        for frame, kind, size in self._frames:
            jacobian_rows_into(self._plant, context, frame, kind, J[row : row + size])
            row += size
        return J

    def calc(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(J*, J_b): m x n and 6 x n (base (ω_WB, v_WB) in world, per joint rate)."""
        M = self._plant.CalcMassMatrix(context)
        return generalized_jacobian(M, self.task_jacobian(context), self._B, self._base_v)

    def generalized_inertia(self, context: Context) -> np.ndarray:
        """H* = H_m − H_bmᵀ H_b⁻¹ H_bm (n x n, SPD): the joints' inertia with the base free (the
        joint torques u give H* q̈_r = u − c at zero momentum)."""
        M = self._plant.CalcMassMatrix(context)
        b = self._base_v
        MB = M @ self._B
        H_bm = MB[b]
        return self._B.T @ MB - H_bm.T @ np.linalg.solve(M[np.ix_(b, b)], H_bm)

    def decoupling_matrix(self, context: Context) -> np.ndarray:
        """Ḡ = J M⁻¹ B (m x n): the task acceleration per joint torque, the decoupling
        controller's matrix (= J* H*⁻¹)."""
        M = self._plant.CalcMassMatrix(context)
        return self.task_jacobian(context) @ np.linalg.solve(M, self._B)

    def acceleration_gain(self, context: Context, model_context: Context) -> np.ndarray | None:
        """Γ = Ḡ Ḡ_model⁻¹ (m x m) at ``context``'s state: when the decoupling controller's model
        (``model_context``'s mass properties, e.g. without an unknown payload) is not the plant,
        the task acceleration it asks for, v, becomes ÿ = Γ v + (a bias mismatch), so near a
        state the loop is ë = −Γ (K_d ė + K_p e): stable only while Γ's eigenvalues have
        positive real parts, and each slowed by its eigenvalue. None unless Ḡ is square."""
        plant = self._plant
        model = model_context.Clone()
        plant.SetPositionsAndVelocities(model, plant.GetPositionsAndVelocities(context))
        G, G_model = self.decoupling_matrix(context), self.decoupling_matrix(model)
        if G.shape[0] != G.shape[1]:
            return None
        return np.linalg.solve(G_model.T, G.T).T

    def rate_amplification(self, context: Context) -> np.ndarray | None:
        """G = J_m J*⁻¹ (m x m): with zero momentum, how much an error in the joint rates moves
        the task velocity the controller forms from them and a true base twist (ẏ_est − ẏ =
        G (ẏ_joints − ẏ), ``loop_analysis.joint_rate_filter_is_stable``). None unless J* is
        square (a redundant arm's joint rates are not set by ẏ alone)."""
        J = self.task_jacobian(context)
        M = self._plant.CalcMassMatrix(context)
        J_star, _ = generalized_jacobian(M, J, self._B, self._base_v)
        if J_star.shape[0] != J_star.shape[1]:
            return None
        return np.linalg.solve(J_star.T, J[:, self._joint_v].T).T

    def momentum_velocity(self, context: Context) -> np.ndarray:
        """J_base H_b⁻¹ h_b (m): the task velocity the system's momentum adds to J* q̇_r (h_b from
        the context's velocities)."""
        M = self._plant.CalcMassMatrix(context)
        v = self._plant.GetVelocities(context)
        b = self._base_v
        h_b = M[b] @ v
        return self.task_jacobian(context)[:, b] @ np.linalg.solve(M[np.ix_(b, b)], h_b)


def manipulability(J_star: np.ndarray) -> tuple[float, float]:
    """(w, σ_min): Yoshikawa's measure w = √det(J* J*ᵀ) (the product of J*'s singular values)
    and the smallest singular value of J* (m x n, n >= m)."""
    s = np.linalg.svd(J_star, compute_uv=False)
    return float(np.prod(s)), float(s[-1])


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "GeneralizedJacobian",
    "manipulability",
]
