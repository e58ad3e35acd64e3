"""The paper's input-output decoupling (feedback-linearising) controller, eqs. (28)-(39), for any
free-floating robot and any stack of end-effector tasks (``tasks``).

The outputs y (m of them: end-effector positions, or poses) obey ÿ = F + Ḡ u with
Ḡ = J M⁻¹ B (m x n, n actuated joints; eqs. 34-36). The law makes ÿ = v (eq. 38), and
v = ÿ_d - Kd ė - Kp e (eq. 39) makes the error obey ë + Kd ė + Kp e = 0 (with the optional
integral term -Ki z, z = ∫e dt, not the paper's: e⃛ + Kd ë + Kp ė + Ki e = 0):

- n = m (the paper): u = Ḡ⁻¹(v - F) (eq. 37);
- n > m: u = Ḡ#(v - F) + (I - Ḡ#Ḡ) u₀ with the dynamically consistent inverse
  Ḡ# = W⁻¹Ḡᵀ(ḠW⁻¹Ḡᵀ)⁻¹, W = BᵀM⁻¹B (the least acceleration energy; Khatib's for B = I), and a
  null-space torque u₀ = -k W⁻¹(q̇_r - q̇_ref) that leaves ÿ unchanged: ``"damp_joints"``
  (q̇_ref = 0) damps the internal motion at the rate k; ``"base_rate"`` servos the joints
  towards the rate q̇_ref that gives the same task velocity with the least base angular
  velocity (zero momentum assumed; :func:`decoupling_law.general_law`);
- n < m: refused (the task needs more outputs than the robot has joints).

All terms come from the controller's own copy of the plant, in Drake's generalized velocities
(base angular and translational velocity in world, then the joint rates).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem, ValueProducer

from ffsat_drake.control import (
    MODES,
    NULL_SPACE_MODES,
    check_law_arguments,
    gain_matrix,
    singularity_error,
)
from ffsat_drake.decoupling_law import general_law, square_law_3
from ffsat_drake.payload_model import PayloadModelInput
from ffsat_drake.plant import (
    base_velocity_indices,
    joint_position_indices,
    new_model_context,
)
from ffsat_drake.tasks import PAPER_TASKS, StackedTasks, Task, desired_size, num_outputs

_KV = JacobianWrtVariable.kV


class InputOutputDecouplingController(LeafSystem):
    """Input-output decoupling of the stacked end-effector outputs (eqs. 28-39 of the paper).

    .. pydrake_system::

        name: InputOutputDecouplingController
        input_ports:
        - estimated_state
        - desired_trajectory
        output_ports:
        - actuation
        - tracking_error
        - condition_number
        - min_singular_value

    ``estimated_state`` is the plant state x = [q; v] the controller believes (size
    ``plant.num_multibody_states()``); ``desired_trajectory`` is each task's block in turn
    (``tasks.DESIRED_SIZES``; the paper's one position task: [y_d; ẏ_d; ÿ_d], 9, world frame).
    ``actuation`` is u (``plant.num_actuators()``, then the ``base_actuation`` wrench's
    rows, if any); ``tracking_error`` is [e; ė] (2m) as seen
    from ``estimated_state``; ``condition_number`` is cond₂(Ḡ) = σ_max/σ_min and
    ``min_singular_value`` σ_min(Ḡ) (1 each).

    With y the stacked outputs, ẏ = J v, ÿ = J v̇ + J̇v and v̇ = M⁻¹(B u - C v) (zero gravity),
    ÿ = F + Ḡ u with F = J̇v - J M⁻¹ C v and Ḡ = J M⁻¹ B (eq. 36).

    Modes: ``"continuous"`` (the paper's ideal: outputs follow the current inputs, computed once
    per change of either input, not when only time changes) or ``"sampled"`` (zero-order hold:
    u, [e; ė], cond and σ_min are four discrete state groups, refreshed from the inputs at
    initialization and every ``control_period`` seconds, offset 0, and output as they are).

    Integral term (``ki`` not 0; sampled mode only): z is a fifth discrete state group (m); the
    tick at t_k = k h (h the period) puts -Ki z_k in v (via the kernel's ÿ_d), z_k =
    h (e_0 + ... + e_(k-1)) (forward Euler), then stores z_(k+1) = z_k + h e_k, e_k = y - y_d at
    its inputs; initialization uses z_0 (zero by default) and does not integrate. Continuous mode
    refuses ki: a continuous z needs a Python DoCalcTimeDerivatives, which Drake calls at every
    integrator stage of every run (ki = 0 too), for an ideal law no shipped scenario runs.

    For the paper's shape (n = m = 3) the law is the closed form of :func:`square_law_3`; any
    other shape uses :func:`general_law` (LAPACK).

    Raises SingularityError (from the output evaluation or the discrete update, hence from
    Simulator.AdvanceTo) when cond(Ḡ) exceeds ``max_condition_number``, σ_min(Ḡ) falls below
    ``min_singular_value``, or anything is not finite, rather than output a meaningless
    torque. Sampled mode checks only at the ticks. A sampled controller's outputs read zeros
    until its initialization event has run (Simulator.Initialize does that).
    """

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        tasks: Sequence[Task] = PAPER_TASKS,
        kp: npt.ArrayLike,
        kd: npt.ArrayLike,
        ki: npt.ArrayLike,
        mode: str,
        control_period: float,
        max_condition_number: float,
        min_singular_value: float,
        null_space: str,
        null_space_gain: float,
        plant_context: Context | None = None,
        base_actuation: npt.ArrayLike | None = None,
        payload_frame: str | None = None,
    ):
        """The settings have no defaults here: ``config.IoDecoupling`` holds them (once), and
        ``builders.io_decoupling_arguments`` gives them from it.

        Args:
        plant: a finalised continuous MultibodyPlant, the controller's own model (keep it
            alive; do not share the one being simulated if you change either).
        tasks: what to track, stacked in this order (default: the paper's end-effector
            position).
        kp, kd: position and velocity gains (eq. 39), per task output: a positive scalar, m
            positive diagonal entries, or an m x m symmetric positive-definite matrix.
        ki: the integral gain [1/s³] per task output, sampled mode only: a scalar >= 0 or m
            numbers >= 0 (a diagonal); 0: the paper's law, with no extra state.
        mode: "continuous" or "sampled".
        control_period: the zero-order-hold period [s] in sampled mode (> 0).
        max_condition_number: the largest cond(Ḡ) accepted (> 1).
        min_singular_value: the smallest σ_min(Ḡ) accepted (>= 0; 0 = no such check).
        null_space: for n > m, "damp_joints" or "base_rate" (the module docstring).
        null_space_gain: k [1/s] (>= 0), the rate of the null-space servo.
        plant_context: the model's mass properties, a context of ``plant`` (e.g. with a
            payload or model errors, ``plant.attach_payload``; as Drake's
            InverseDynamicsController takes one); None: ``plant``'s own.
        base_actuation: more columns of the actuation matrix B beside the plant's actuators
            (nv x k generalized forces: the base wrench rows a thruster allocation makes,
            ``thrust_allocation``); ``actuation`` is then [u; w] (n + k), and the law's rules
            (square, redundant, under-actuated) count n + k inputs. None: the plant's alone.
        payload_frame: if given, a ``payload_model`` input port (π, 10) whose payload, held at
            this frame, the model carries from the tick it changes (``payload_model``).
        """
        super().__init__()
        extra = None if base_actuation is None else np.asarray(base_actuation, dtype=float)
        tasks = check_law_arguments(
            plant,
            tasks,
            base_actuation=extra,
            mode=mode,
            null_space=null_space,
            control_period=control_period,
            max_condition_number=max_condition_number,
            min_singular_value=min_singular_value,
            null_space_gain=null_space_gain,
        )
        m = num_outputs(tasks)
        self._B = plant.MakeActuationMatrix()  # [B, the base's columns]
        self._B = self._B if extra is None else np.hstack([self._B, extra])
        self._plant_context = plant_context
        self._plant = plant
        self._tasks = tasks
        self._Kp = gain_matrix(kp, name="kp", size=m)
        self._Kd = gain_matrix(kd, name="kd", size=m)
        self._K = np.hstack([self._Kp, self._Kd])  # v_cmd = ÿ_d - K [e; ė].
        ki_diagonal = np.diag(gain_matrix(ki, name="ki", size=m, nonnegative_diagonal=True))
        self._ki = ki_diagonal.copy() if ki_diagonal.any() else None  # None: no state, no work
        if self._ki is not None and mode == "continuous":
            given = np.asarray(ki, dtype=float).tolist()  # on one line, whatever its type
            raise ValueError(f"ki = {given} in mode 'continuous'; expected 0, or mode 'sampled'")
        self._mode = mode
        self._control_period = float(control_period)
        self._max_condition_number = float(max_condition_number)
        self._min_singular_value = float(min_singular_value)
        self._null_space = null_space
        # [k, base_rate?] for general_law.
        self._null_gains = np.array([null_space_gain, float(null_space == "base_rate")])
        self._ticks, self._seconds = 0, 0.0
        self._set_model_terms()
        self._declare_ports()
        self._payload_model = payload_frame and PayloadModelInput(
            self, plant=plant, frame=payload_frame, model_context=plant_context
        )

    def _set_model_terms(self) -> None:
        """What the law reads of the model and never changes: B, the task frames, the index
        sets, the stacked tasks, and the sizes of the result's parts [u, e ė, cond, σ_min]."""
        plant, tasks = self._plant, self._tasks
        m, nu = num_outputs(tasks), self._B.shape[1]
        self._frames = [plant.GetFrameByName(task.frame) for task in tasks]
        self._frame_W = plant.world_frame()
        self._p_EoE = np.zeros((3, 1))
        self._q_r_indices = joint_position_indices(plant)
        self._base_v = base_velocity_indices(plant)
        self._paper_shape = m == 3 and nu == 3 and tasks[0].kind == "position"
        self._stacked = StackedTasks(plant, tasks)
        self._desired_index, self._no_ki_z = self._stacked.desired_index, np.zeros(m)
        self._sizes = (nu, 2 * m, 1, 1)

    def _declare_ports(self) -> None:
        """The two inputs, the workspace cache, and the four outputs: computed from the cache
        (continuous) or the hold's discrete state (sampled, :meth:`_declare_hold`)."""
        plant, continuous = self._plant, self._mode == "continuous"
        m = num_outputs(self._tasks)
        self._estimated_state_input = self.DeclareVectorInputPort(
            "estimated_state", plant.num_multibody_states()
        )
        self._desired_trajectory_input = self.DeclareVectorInputPort(
            "desired_trajectory", desired_size(self._tasks)
        )

        # The controller's own plant context and its [u, e, ė, cond, σ_min] result, one pair
        # per root context (as Drake's C++ InverseDynamics keeps its plant context). Continuous
        # mode computes it here, once per change of either input (not when only time changes);
        # sampled mode computes into it from the update event, so it is scratch there.
        self._workspace_cache = self.DeclareCacheEntry(
            "the plant context at the estimated state and u, e, edot, cond, sigma_min of Gbar",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(self._new_workspace()),
                calc=self._calc_result if continuous else lambda context, value: None,
            ),
            prerequisites_of_calc=(
                {self.all_input_ports_ticket()} if continuous else {self.nothing_ticket()}
            ),
        )

        names = ("actuation", "tracking_error", "condition_number", "min_singular_value")
        if continuous:
            source = {self._workspace_cache.ticket()}
            ports = [
                self.DeclareVectorOutputPort(
                    name, size, self._output_calc(part), prerequisites_of_calc=source
                )
                for part, (name, size) in enumerate(zip(names, self._sizes, strict=True))
            ]
        else:
            self._declare_hold(m)
            ports = [
                self.DeclareStateOutputPort(name, index)
                for name, index in zip(names, self._held, strict=True)
            ]
        (
            self._actuation_output,
            self._tracking_error_output,
            self._condition_number_output,
            self._min_singular_value_output,
        ) = ports

    def _declare_hold(self, m: int) -> None:
        """The sampled mode's hold: the four parts are discrete state groups, sampled by one
        update at initialization and every period; the outputs are the groups themselves (state
        output ports: no Python runs when the plant reads the torque). z (m), after them, when
        there is an integral term."""
        self._held = [self.DeclareDiscreteState(size) for size in self._sizes]
        if self._ki is not None:
            self._z = self.DeclareDiscreteState(m)
        self.DeclareInitializationDiscreteUpdateEvent(
            lambda context, state: self._calc_held_update(context, state, integrate=False)
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._control_period, offset_sec=0.0, update=self._calc_held_update
        )

    # Accessors.
    def get_estimated_state_input_port(self):
        return self._estimated_state_input

    def get_desired_trajectory_input_port(self):
        return self._desired_trajectory_input

    def get_actuation_output_port(self):
        return self._actuation_output

    def get_tracking_error_output_port(self):
        return self._tracking_error_output

    def get_condition_number_output_port(self):
        return self._condition_number_output

    def get_min_singular_value_output_port(self):
        return self._min_singular_value_output

    @property
    def tasks(self) -> tuple[Task, ...]:
        return self._tasks

    @property
    def kp(self) -> np.ndarray:
        """Kp as an m x m matrix (a copy)."""
        return self._Kp.copy()

    @property
    def kd(self) -> np.ndarray:
        """Kd as an m x m matrix (a copy)."""
        return self._Kd.copy()

    @property
    def ki(self) -> np.ndarray:
        """Ki as an m x m diagonal matrix (a copy; zero without the integral term)."""
        return np.diag(self._ki) if self._ki is not None else np.zeros_like(self._Kp)

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def control_period(self) -> float:
        return self._control_period

    @property
    def max_condition_number(self) -> float:
        return self._max_condition_number

    def compute_time(self) -> tuple[int, float]:
        """(evaluations, seconds): the law's evaluations so far (one per tick in sampled mode)
        and the wall time they took."""
        return self._ticks, self._seconds

    def _new_workspace(self) -> _Workspace:
        """A new plant context with the model's mass properties, in its workspace (with the
        hold's next discrete values in sampled mode)."""
        plant_context = new_model_context(self._plant, self._plant_context)
        held = None if self._mode == "continuous" else self.AllocateDiscreteVariables()
        # The hold writes every group it has: the four parts and z (SetFrom sets them all).
        assert held is None or held.num_groups() == len(self._held) + (self._ki is not None)
        return _Workspace(plant_context, self._sizes, self._Kp.shape[0], self._stacked, held)

    def calc_law(self, estimated_state: npt.ArrayLike, desired_trajectory: npt.ArrayLike) -> dict:
        """The law at one input pair, outside a simulation (for analysis and tests):
        {"u", "e", "e_dot", "G" (Ḡ, m x n), "cond", "sigma_min"}, copies (z = 0). Raises
        SingularityError as the ports would."""
        context = self.CreateDefaultContext()
        self._estimated_state_input.FixValue(context, np.asarray(estimated_state, dtype=float))
        self._desired_trajectory_input.FixValue(
            context, np.asarray(desired_trajectory, dtype=float)
        )
        workspace = self._new_workspace()
        self._compute(context, workspace)
        m = self._Kp.shape[0]
        return {
            "u": workspace.u.copy(),
            "e": workspace.error[:m].copy(),
            "e_dot": workspace.error[m:].copy(),
            "G": workspace.G.copy(),
            "cond": float(workspace.cond[0]),
            "sigma_min": float(workspace.sigma_min[0]),
        }

    # Calculations.
    def _calc_result(self, context: Context, value: AbstractValue) -> None:
        """The continuous mode's cache entry calculation."""
        start = time.perf_counter()
        self._compute(context, value.get_mutable_value())
        self._ticks += 1
        self._seconds += time.perf_counter() - start

    def _compute(self, context: Context, workspace: _Workspace) -> None:
        """Computes [u, e, ė, cond(Ḡ), σ_min(Ḡ)] (eqs. 28-39) from the two inputs into
        ``workspace``."""
        x = self._estimated_state_input.Eval(context)
        # Drake aborts on a non-finite state; a sum is non-finite iff an entry is (sum of a list:
        # cheaper than numpy's reductions at this size).
        if not math.isfinite(sum(x.tolist())):
            self._raise(context, x, f"non-finite estimated state {x.tolist()}")
        desired = self._desired_trajectory_input.Eval(context)
        ki_z = None if self._ki is None else self._ki * context.get_discrete_state(self._z).value()
        plant, plant_context = self._plant, workspace.plant_context
        plant.SetPositionsAndVelocities(plant_context, x)
        if self._payload_model:
            self._payload_model.apply(context, plant_context)
        if self._paper_shape:
            frame_E, frame_W, p_EoE, kV = self._frames[0], self._frame_W, self._p_EoE, _KV
            checked = square_law_3(
                x,
                desired if ki_z is None else np.concatenate([desired[:6], desired[6:] - ki_z]),
                plant.CalcPointsPositions(plant_context, frame_E, p_EoE, frame_W),
                plant.CalcJacobianTranslationalVelocity(
                    plant_context, kV, frame_E, p_EoE, frame_W, frame_W
                ),
                plant.CalcBiasTranslationalAcceleration(
                    plant_context, kV, frame_E, p_EoE, frame_W, frame_W
                ),
                plant.CalcMassMatrix(plant_context),
                plant.CalcBiasTerm(plant_context),
                self._K,
                self._B,
                workspace.result,
                workspace.G,
            )
        else:
            workspace.write_tasks(plant_context, desired)  # y, J, J̇v
            checked = general_law(
                x,
                workspace.y,
                desired,
                self._desired_index,
                self._no_ki_z if ki_z is None else ki_z,
                workspace.J,
                workspace.Jdot_v,
                plant.CalcMassMatrix(plant_context),
                plant.CalcBiasTerm(plant_context),
                self._K,
                self._B,
                self._base_v,
                self._null_gains,
                workspace.result,
                workspace.G,
            )
        sigma_min = workspace.sigma_min[0]
        if not (checked <= self._max_condition_number and sigma_min >= self._min_singular_value):
            cond = workspace.cond[0]
            if cond > self._max_condition_number:
                what = (
                    f"dynamic singularity: cond(Gbar) = {cond:.6g} exceeds "
                    f"max_condition_number = {self._max_condition_number:.6g}"
                )
            elif sigma_min < self._min_singular_value:
                what = (
                    f"dynamic singularity: sigma_min(Gbar) = {sigma_min:.6g} is below "
                    f"min_singular_value = {self._min_singular_value:.6g}"
                )
            elif not np.isfinite(workspace.G).all():
                what = f"non-finite Gbar = {workspace.G.tolist()}"
            else:
                what = (
                    f"non-finite result [u, e, edot, cond, sigma_min] = "
                    f"{workspace.result.tolist()} (desired trajectory {desired.tolist()})"
                )
            self._raise(context, x, what)

    def _raise(self, context: Context, x: np.ndarray, what: str) -> None:
        raise singularity_error(self, context, x[self._q_r_indices], what)

    def _output_calc(self, part: int):
        def calc(context, output) -> None:
            output.SetFromVector(self._workspace_cache.Eval(context).parts[part])

        return calc

    def _calc_held_update(
        self, context: Context, discrete_state: DiscreteValues, integrate: bool = True
    ) -> None:
        """The hold: samples the four parts from the inputs; a periodic tick also adds h e to z.
        The next values are written into the workspace's own DiscreteValues through views made
        once, then set in one SetFrom (four set_value calls cost ~2x as much)."""
        start = time.perf_counter()
        workspace = self._workspace_cache.Eval(context)  # scratch: no prerequisites
        self._compute(context, workspace)
        self._ticks += 1
        self._seconds += time.perf_counter() - start
        for view, part in workspace.held_parts:
            view[...] = part
        if self._ki is not None:  # SetFrom writes every group: z too
            z = context.get_discrete_state(self._z).value()
            workspace.held_z[...] = (
                z + self._control_period * workspace.error[: z.size] if integrate else z
            )
        discrete_state.SetFrom(workspace.held)


class _Workspace:
    """A controller's per-context cache value: its plant context, the result
    [u, e, ė, cond, σ_min] with a view of each part, Ḡ (for the error message), and the general
    law's y, J, J̇v with the stacked tasks' writer into them (``write_tasks(plant_context,
    desired)``, its views made once)."""

    def __init__(
        self,
        plant_context: Context,
        sizes: tuple[int, ...],
        m: int,
        stacked,
        held: DiscreteValues | None = None,
    ):
        self.plant_context, self.sizes, self.stacked = plant_context, sizes, stacked
        self.result = np.zeros(sum(sizes))
        self.parts = np.split(self.result, np.cumsum(sizes)[:-1])
        self.u, self.error, self.cond, self.sigma_min = self.parts
        self.G = np.zeros((m, sizes[0]))
        nv = plant_context.get_continuous_state().num_v()
        self.y, self.Jdot_v, self.J = np.zeros(m), np.zeros(m), np.zeros((m, nv))
        self.write_tasks = stacked.writer(self.y, self.J, self.Jdot_v)
        # The hold's next discrete values (sampled mode: [u, e ė, cond, σ_min], then z if any),
        # with a view of each group: (view, part) for the four parts, and z's view.
        self.held = held
        views = [] if held is None else [held.get_mutable_value(i) for i in range(len(sizes))]
        self.held_parts = list(zip(views, self.parts, strict=True)) if views else []
        with_z = held is not None and held.num_groups() > len(sizes)
        self.held_z = held.get_mutable_value(len(sizes)) if with_z else None

    def __deepcopy__(self, memo):  # the Clone of a context clones its cache value
        held = None if self.held is None else self.held.Clone()
        clone = _Workspace(
            self.plant_context.Clone(), self.sizes, self.G.shape[0], self.stacked, held
        )
        clone.result[:] = self.result
        clone.G[:] = self.G
        return clone


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "InputOutputDecouplingController",
    "MODES",
    "NULL_SPACE_MODES",
]
