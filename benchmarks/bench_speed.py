"""Speed of the simulation against what the same loop costs without Python (a script, not a test).

    python benchmarks/bench_speed.py            # everything, ~11 min on 2 idle cores
    python benchmarks/bench_speed.py --quick    # a subset, ~1.5 min: shorter runs, no full run
    python benchmarks/bench_speed.py --out /tmp/RESULTS.md   # write the report elsewhere
    python benchmarks/bench_speed.py --quick --robots dual_arm   # sections 1-3: one robot
    python benchmarks/bench_speed.py --quick --laws gjm_rmrc     # and one law on each robot

Measured in one run, on this machine, each number the minimum of ``--repeat`` repeats (the
machine may be shared: the minimum is the least disturbed):

1. one controller evaluation [us], continuous (the actuation output after an input change) and
   sampled (the periodic update after an input change), on a standalone controller context,
   next to what its Drake calls cost alone: the same pydrake calls from plain Python, and the
   Python stand-in of 3 (a system that makes them and nothing else) in the sampled harness;
2. the loop (``Simulator.AdvanceTo``) of scenario 6 (every noise channel active, loggers on),
   sampled 1 ms and continuous: cost per simulated second, real-time factor, integrator steps;
3. the FLOOR, measured next to 2 (interleaved): the same diagram (``build_diagram(controller=)``:
   the same plant, noise, trajectory, loggers and integrator) with the controller replaced by
   C++ systems that replay the torques the project commanded at every tick, through a
   ``ZeroOrderHold`` at the control period (plus zero ``MatrixGain``s that read the noisy
   measurement and the desired trajectory at every tick, as the controller does). Same
   trajectory, same events, same integrator steps: what the loop costs without Python;
4. the baseline a user would otherwise write: the tests' numpy model of the paper's equations
   (``tests/paper_reference.py``) closed with the decoupling law and integrated by
   ``scipy.integrate.solve_ivp`` (the continuous law without noise, and the sampled law with
   noise draws; scipy comes with the test extra: ``pip install -e ".[test]"``);
5. the runner, ``python -m ffsat_drake.run`` in a subprocess: its start-up (a tiny run with
   ``--jobs 1`` and ``--jobs 2``), the 1 -> 2 process speed-up on an even workload (8 scenarios
   x 100 s), and the full default run (9 scenarios x 100 s, figures) with 2 and 1 processes;
6. cost and peak memory against simulated duration (25, 50, 100 s of scenario 6, each
   ``simulate()`` in a fresh child process: ``ru_maxrss``).

Sections 1-3 run for each robot of ``--robots`` (default every shipped one,
``config.files.ROBOTS``: "paper", "dual_arm", "redundant_7dof"), on its own scenario 6
(``load_scenarios(robot=NAME)[6]``), each against its own floor: the replay of that robot's own
commanded torques (n = ``plant.num_actuators()``), with that robot's port sizes (the state, the
desired vector, [e; ė] of 2m). The paper's robot keeps its sections as above; a table "per
robot" puts all of them side by side, with the <= 1.5x aim per robot. The continuous loop of
the robots other than the paper's (25-50x their floor) runs in half of the repeats (``--quick``:
once), the table says so. Sections 4-6 are the paper's robot's whatever ``--robots`` says.

Every law of ``--laws`` (default all, ``config.controllers.LAWS``) runs on each robot of
``--robots`` against its own floor (the replay of that robot's and law's torques), loop,
stand-in and floor as in 2-3, with the ratio in wall and in this thread's CPU time (the aim,
<= 2x, on the CPU ratio: the machine may be shared), and what each of the law's pydrake calls
costs in the order the controller makes them (:func:`drake_call_costs`). A law that
``simulation.check_scenario`` refuses on a robot is listed with the reason.

Prints the ratios and writes ``benchmarks/RESULTS.md`` (numbers, machine, load, versions, date);
the hand-written change log below the marker line in that file is kept.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from machine import load, machine_lines

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).with_name("RESULTS.md")
MARKER = (
    "<!-- bench_speed.py rewrites everything above this line; the change log below is kept. -->"
)
SCENARIO = 6  # every noise channel active (Table 1)
TARGETS = {
    "floor_ratio": 1.5,  # project / floor per simulated second, at most
    "scipy_speedup": 20.0,  # scipy / project per simulated second, at least
    "full_run": 30.0,  # s, at most
    "linearity": 0.05,  # CPU times within 5 % of a straight line in the duration
    "jobs_speedup": 1.8,  # --jobs 2 over --jobs 1, at least
    "law_floor_ratio": 2.0,  # every robot and law / its own floor (CPU time), at most
}


# ---------------------------------------------------------------------------------------------
# The machine.


# ---------------------------------------------------------------------------------------------
# 1. One controller evaluation.


def _evaluation_states(scenario) -> list[np.ndarray]:
    """Two nearby states of the robot's initial pose (unit quaternion, base at the origin, the
    scenario's initial joint angles), differing in the rates (0.01 and 0.02 everywhere), so that
    alternating them recomputes."""
    from ffsat_drake.builders import make_robot_plant

    plant = make_robot_plant(scenario)
    x = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
    states = [x.copy(), x.copy()]
    states[0][plant.num_positions() :], states[1][plant.num_positions() :] = 0.01, 0.02
    return states


def _timed_us(f, *, n: int, repeat: int, clock=time.perf_counter) -> float:
    """The least time per call of f(k), k = 0..n-1, over ``repeat`` loops [us], by ``clock``
    (wall time; ``time.thread_time`` counts only this thread's CPU, for a shared machine)."""
    best = np.inf
    for _ in range(repeat):
        start = clock()
        for k in range(n):
            f(k)
        best = min(best, clock() - start)
    return best / n * 1e6


def controller_evaluation_us(
    mode: str,
    *,
    n: int,
    repeat: int,
    robot: str = "paper",
    controller=None,
    clock=time.perf_counter,
    scenario=None,
) -> float:
    """The cost of one evaluation [us] of the robot's scenario-6 controller
    (``builders.make_controller``): the input changes (two states alternate, so every call
    recomputes; the desired trajectory at t = 0), minus the cost of changing the input alone.
    ``controller`` (sampled harness only) replaces the project's, e.g. by the Python
    stand-in; ``clock`` as in :func:`_timed_us`; ``scenario`` replaces the robot's scenario 6
    (e.g. with another law)."""
    from ffsat_drake.builders import make_controller, trajectory_source

    if scenario is None:
        scenario = _scenario(1.0, mode, robot=robot)
    if controller is None:
        controller = make_controller(scenario)
    context = controller.CreateDefaultContext()
    states = _evaluation_states(scenario)
    desired = trajectory_source(scenario)  # evaluate(t): (len(t), size)
    controller.GetInputPort("desired_trajectory").FixValue(context, desired.evaluate([0.0])[0])
    fixed = controller.GetInputPort("estimated_state").FixValue(context, states[0])
    output = controller.GetOutputPort("actuation")

    def change(k):  # GetMutableData() notifies the dependents (a plain write would not)
        fixed.GetMutableData().get_mutable_value().SetFromVector(states[k & 1])

    if mode == "continuous":

        def evaluate(k):
            change(k)
            output.Eval(context)
    else:

        def evaluate(k):
            change(k)
            controller.EvalUniquePeriodicDiscreteUpdate(context)

    timed = lambda f: _timed_us(f, n=n, repeat=repeat, clock=clock)  # noqa: E731
    return timed(evaluate) - timed(change)


def _law_calls(plant, tasks, *, bias: bool = True):
    """The pydrake plant queries a law cannot do without, as one function of a plant context
    (after SetPositionsAndVelocities), as the controller makes them: per position task the
    point's position, translational Jacobian and bias acceleration; per pose or orientation
    task the frame's pose, spatial Jacobian and spatial bias acceleration; then the mass matrix
    and the bias term. ``bias=False`` (the baselines, which need J* only): no bias
    accelerations and no bias term. The paper's robot: five queries (three without bias)."""
    from pydrake.multibody.tree import JacobianWrtVariable

    W, p, p3, kV = plant.world_frame(), _P_EoE, _P_EoE[:, 0], JacobianWrtVariable.kV
    layout = [(plant.GetFrameByName(task.frame), task.kind != "position") for task in tasks]

    def calls(pc):
        for E, rotation in layout:
            if rotation:
                plant.CalcRelativeTransform(pc, W, E)
                plant.CalcJacobianSpatialVelocity(pc, kV, E, p3, W, W)
                if bias:
                    plant.CalcBiasSpatialAcceleration(pc, kV, E, p3, W, W)
            else:
                plant.CalcPointsPositions(pc, E, p, W)
                plant.CalcJacobianTranslationalVelocity(pc, kV, E, p, W, W)
                if bias:
                    plant.CalcBiasTranslationalAcceleration(pc, kV, E, p, W, W)
        plant.CalcMassMatrix(pc)
        if bias:
            plant.CalcBiasTerm(pc)

    return calls


def drake_calls_us(*, n: int, repeat: int, robot: str = "paper", clock=time.perf_counter) -> float:
    """The pydrake calls of one evaluation from plain Python, on one plant context [us]:
    SetPositionsAndVelocities and the plant queries of :func:`_law_calls` (the state
    alternates)."""
    from ffsat_drake.builders import make_robot_plant

    scenario = _scenario(1.0, robot=robot)
    plant = make_robot_plant(scenario)
    pc = plant.CreateDefaultContext()
    queries = _law_calls(plant, scenario.tasks())
    states = _evaluation_states(scenario)

    def calls(k):
        plant.SetPositionsAndVelocities(pc, states[k & 1])
        queries(pc)

    return _timed_us(calls, n=n, repeat=repeat, clock=clock)


# ---------------------------------------------------------------------------------------------
# 2, 3. The loop and its floor.


def _scenario(
    duration: float,
    controller: str = "sampled",
    scenario_id: int = SCENARIO,
    robot: str = "paper",
    law: str = "io_decoupling",
):
    """Scenario ``scenario_id`` of the shipped robot ``robot`` (``config.files.ROBOTS``), run
    for ``duration`` s with the control law ``law`` (``config.controllers.LAWS``; a baseline
    with its default gains), the decoupling law in mode ``controller`` (the baselines are
    sampled). Not validated (:func:`law_scenario` is)."""
    from ffsat_drake.config import load_scenarios, with_changes

    scenario = load_scenarios(robot=robot)[scenario_id]
    if law != "io_decoupling":
        return with_changes(scenario, law=law, duration=duration)
    mode = dataclasses.replace(scenario.controller, mode=controller)
    return dataclasses.replace(scenario, duration=duration, controller=mode)


def _is_decoupling(scenario) -> bool:
    return type(scenario.controller).__name__ == "IoDecoupling"


def law_scenario(duration: float, *, robot: str, law: str):
    """:func:`_scenario` of ``law`` on ``robot``, validated and checked as run and sweep check
    it (``simulation.check_scenario``), or the reason it is refused (a str): e.g. a baseline
    cannot take paper_wheels' base task, and the 7-joint arm's lightest joint refuses the
    baselines' default joint servo."""
    from ffsat_drake.config import validate
    from ffsat_drake.simulation import check_scenario

    try:
        scenario = validate(_scenario(duration, robot=robot, law=law))
        check_scenario(scenario)
    except ValueError as error:  # ConfigError, ModelError
        return f"refused: {str(error).split(': ', 1)[-1]}"
    return scenario


#: The controller's output ports, in the order of the replayed [u; e; ė; cond; σ_min].
OUTPUT_NAMES = ("actuation", "tracking_error", "condition_number", "min_singular_value")


def robot_sizes(scenario) -> dict:
    """The sizes the controller's stand-ins must have, from the robot's own controller and
    trajectory: n actuators, m task outputs, nx the state (estimated_state), nd the desired
    vector (desired_trajectory), and ``outputs``, each output port's size (n, 2m, 1, 1)."""
    from ffsat_drake.builders import make_controller, trajectory_source

    controller = make_controller(scenario)
    outputs = {name: controller.GetOutputPort(name).size() for name in OUTPUT_NAMES}
    return {
        "n": outputs["actuation"],
        "m": outputs["tracking_error"] // 2,
        "nx": controller.GetInputPort("estimated_state").size(),
        "nd": trajectory_source(scenario).GetOutputPort("desired_trajectory").size(),
        "outputs": outputs,
    }


def record_commands(scenario):
    """Runs the project once and returns the controller's outputs at every tick: (times, values),
    values = [u; e; ė; cond; σ_min] ((n + 2m + 2) x K), for the floor's replay."""
    from pydrake.systems.primitives import LogVectorOutput

    from ffsat_drake.simulation import build_diagram, make_simulator

    loggers = {}

    def add_loggers(builder, handles):
        for name in OUTPUT_NAMES:
            port = handles.controller.GetOutputPort(name)
            loggers[name] = LogVectorOutput(
                port, builder, publish_period=scenario.controller.period
            )

    built = build_diagram(scenario, add_extras=add_loggers)
    simulator = make_simulator(built, scenario)
    simulator.Initialize()
    simulator.AdvanceTo(scenario.duration)
    logs = [loggers[name].FindLog(simulator.get_context()) for name in OUTPUT_NAMES]
    # A periodic log at t_k (k >= 1) publishes before that tick's update: it holds the value
    # used on [t_(k-1), t_k). Shift by one, so that the replay holds on [t_k, t_(k+1)) what the
    # controller held there (the last column only pads: a zero-order hold of K breaks has K - 1
    # segments).
    values = np.vstack([log.data() for log in logs])
    return logs[0].sample_times(), np.hstack([values[:, 1:], values[:, -1:]])


def cpp_stand_in(*, sizes: dict, times: np.ndarray, values: np.ndarray, period: float):
    """A Diagram with the controller's ports (``robot_sizes``), all C++: replayed [u; e; ė;
    cond; σ_min] (+ 0 · the estimated state + 0 · the desired trajectory, so that both inputs
    are evaluated at every tick, as the controller does) through a ZeroOrderHold at
    ``period``, split into the four outputs (so that the diagram logs the same signals as with
    the controller)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import (
        Adder,
        Demultiplexer,
        MatrixGain,
        TrajectorySource,
        ZeroOrderHold,
    )
    from pydrake.trajectories import PiecewisePolynomial

    n = values.shape[0]
    assert n == sum(sizes["outputs"].values()), (n, sizes)
    builder = DiagramBuilder()
    replay = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, values)))
    reads_state = builder.AddSystem(MatrixGain(np.zeros((n, sizes["nx"]))))
    reads_desired = builder.AddSystem(MatrixGain(np.zeros((n, sizes["nd"]))))
    adder = builder.AddSystem(Adder(3, n))
    hold = builder.AddSystem(ZeroOrderHold(period, n))
    split = builder.AddSystem(Demultiplexer([sizes["outputs"][name] for name in OUTPUT_NAMES]))
    builder.Connect(replay.get_output_port(), adder.get_input_port(0))
    builder.Connect(reads_state.get_output_port(), adder.get_input_port(1))
    builder.Connect(reads_desired.get_output_port(), adder.get_input_port(2))
    builder.Connect(adder.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), split.get_input_port())
    builder.ExportInput(reads_state.get_input_port(), "estimated_state")
    builder.ExportInput(reads_desired.get_input_port(), "desired_trajectory")
    for i, name in enumerate(OUTPUT_NAMES):
        builder.ExportOutput(split.get_output_port(i), name)
    return builder.Build()


def python_minimum(scenario, *, times: np.ndarray, values: np.ndarray, period: float = 1e-3):
    """A Python LeafSystem with the controller's ports that makes, at every tick, the pydrake
    calls the decoupling law cannot do without (both inputs, SetPositionsAndVelocities into its
    own plant context, the plant queries of :func:`_law_calls` for the scenario's robot and
    tasks, four discrete groups written) and no arithmetic; it holds the replayed torques. What
    any Python controller of this law costs."""
    from pydrake.systems.framework import LeafSystem

    from ffsat_drake.builders import make_robot_plant

    sizes = robot_sizes(scenario)
    split_at = np.cumsum([sizes["outputs"][name] for name in OUTPUT_NAMES])[:-1]

    class PythonMinimum(LeafSystem):
        def __init__(self):
            super().__init__()
            self._plant = make_robot_plant(scenario)
            self._plant_context = self._plant.CreateDefaultContext()  # a benchmark: one context
            self._queries = _law_calls(self._plant, scenario.tasks(), bias=_is_decoupling(scenario))
            self._x = self.DeclareVectorInputPort("estimated_state", sizes["nx"])
            self._d = self.DeclareVectorInputPort("desired_trajectory", sizes["nd"])
            self._held = [self.DeclareDiscreteState(sizes["outputs"][n]) for n in OUTPUT_NAMES]
            # The replayed (u, [e; ė], cond, σ_min) of every tick, split once here, so that the
            # update's own Python is one index (the stand-in should cost only its calls).
            self._replay = [
                tuple(part.copy() for part in np.split(values[:, k], split_at))
                for k in range(values.shape[1])
            ]
            self._last = values.shape[1] - 1
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
            for name, index in zip(OUTPUT_NAMES, self._held, strict=True):
                self.DeclareStateOutputPort(name, index)

        def _update(self, context, discrete_state):
            plant, pc = self._plant, self._plant_context
            x = self._x.Eval(context)
            self._d.Eval(context)
            plant.SetPositionsAndVelocities(pc, x)
            self._queries(pc)
            u, err, cond, sigma = self._replay[min(round(context.get_time() / period), self._last)]
            held_u, held_err, held_cond, held_sigma = self._held
            discrete_state.set_value(held_u, u)
            discrete_state.set_value(held_err, err)
            discrete_state.set_value(held_cond, cond)
            discrete_state.set_value(held_sigma, sigma)

    return PythonMinimum()


_P_EoE = np.zeros((3, 1))


def time_loop(scenario, controller=None) -> dict:
    """Builds the scenario's diagram (with ``controller`` instead of the project's, if given)
    and times AdvanceTo alone: wall time, and this thread's CPU time (``time.thread_time``: on
    a shared machine, without the time the loop waited for a core)."""
    from ffsat_drake.simulation import build_diagram, make_simulator

    built = build_diagram(scenario, controller=controller)
    simulator = make_simulator(built, scenario)
    simulator.Initialize()
    start, cpu = time.perf_counter(), time.thread_time()
    simulator.AdvanceTo(scenario.duration)
    wall, cpu = time.perf_counter() - start, time.thread_time() - cpu
    plant_context = built.plant.GetMyContextFromRoot(simulator.get_context())
    return {
        "wall": wall,
        "cpu": cpu,
        "steps": simulator.get_num_steps_taken(),
        "x_final": built.plant.GetPositionsAndVelocities(plant_context),
        "loggers": len(built.loggers),
    }


def loop_and_floor(
    *,
    duration: float,
    repeat: int,
    robot: str = "paper",
    continuous: int | None = None,
    law: str = "io_decoupling",
) -> dict:
    """The project's loop (sampled and, for the decoupling law, continuous), the Python
    stand-in and the floor of the robot's scenario 6 with ``law``, interleaved in each repeat;
    the floor replays that robot's and law's own commanded torques. ``continuous``: in how many
    of the repeats the continuous loop runs (default all; 0: not measured; never for a
    baseline, which is sampled)."""
    if law == "io_decoupling":
        sampled, continuous_scenario = (
            _scenario(duration, "sampled", robot=robot),
            _scenario(duration, "continuous", robot=robot),
        )
        from ffsat_drake.config import ConfigError, validate

        try:
            validate(continuous_scenario)
        except ConfigError:  # e.g. paper_flying: the wheels' unloading is sampled only
            continuous = 0
    else:
        sampled, continuous = law_scenario(duration, robot=robot, law=law), 0
        assert not isinstance(sampled, str), sampled
    continuous = repeat if continuous is None else min(continuous, repeat)
    times, values = record_commands(sampled)
    sizes = robot_sizes(sampled)
    runs = {"sampled": [], "floor": [], "python_minimum": [], "continuous": []}
    period = sampled.controller.period
    for i in range(repeat):
        runs["floor"].append(
            time_loop(sampled, cpp_stand_in(sizes=sizes, times=times, values=values, period=period))
        )
        runs["python_minimum"].append(
            time_loop(sampled, python_minimum(sampled, times=times, values=values, period=period))
        )
        runs["sampled"].append(time_loop(sampled))
        if i < continuous:
            runs["continuous"].append(time_loop(continuous_scenario))
    out = {
        "robot": robot,
        "law": law,
        "n": sizes["n"],
        "m": sizes["m"],
        "loggers": runs["sampled"][0]["loggers"],
    }
    for key, measured in runs.items():
        if not measured:
            continue
        wall = min(m["wall"] for m in measured)
        out[key] = {
            "per_sim_s": wall / duration,
            "cpu_per_sim_s": min(m["cpu"] for m in measured) / duration,
            "rtf": duration / wall,
            "steps_per_s": measured[0]["steps"] / duration,
            "walls": [m["wall"] for m in measured],
        }
    drift = np.abs(runs["floor"][0]["x_final"] - runs["sampled"][0]["x_final"]).max()
    out["floor"]["state_difference"] = float(drift)
    per_tick = {key: out[key]["per_sim_s"] * period * 1e6 for key in runs if key in out}
    out["floor_per_tick_us"] = per_tick["floor"]
    out["python_per_tick_us"] = per_tick["sampled"] - per_tick["floor"]
    out["python_minimum_per_tick_us"] = per_tick["python_minimum"] - per_tick["floor"]
    return out


def drake_call_costs(*, robot: str, law: str, n: int, repeat: int) -> dict:
    """What each of the law's pydrake calls costs in the order the controller makes them [us,
    this thread's CPU]: on one plant context whose state alternates (so that every call
    recomputes what it needs), SetPositionsAndVelocities alone, then with each group of plant
    queries added in turn (the task frames' positions, which pay the position kinematics;
    their Jacobians; their bias accelerations, which pay the velocity kinematics; M; C v). Each
    entry is the increase over the previous one: that call's share of a tick."""
    from pydrake.multibody.tree import JacobianWrtVariable

    from ffsat_drake.builders import make_robot_plant

    scenario = _scenario(1.0, robot=robot, law=law)
    plant = make_robot_plant(scenario)
    pc = plant.CreateDefaultContext()
    states = _evaluation_states(scenario)
    W, p, p3, kV = plant.world_frame(), _P_EoE, _P_EoE[:, 0], JacobianWrtVariable.kV
    frames = [(plant.GetFrameByName(t.frame), t.kind != "position") for t in scenario.tasks()]
    groups = {
        "SetPositionsAndVelocities": lambda: None,
        "frame positions (CalcPointsPositions / CalcRelativeTransform)": lambda: [
            plant.CalcRelativeTransform(pc, W, E) if r else plant.CalcPointsPositions(pc, E, p, W)
            for E, r in frames
        ],
        "Jacobians (CalcJacobianTranslationalVelocity / SpatialVelocity)": lambda: [
            plant.CalcJacobianSpatialVelocity(pc, kV, E, p3, W, W)
            if r
            else plant.CalcJacobianTranslationalVelocity(pc, kV, E, p, W, W)
            for E, r in frames
        ],
        "bias accelerations (CalcBiasTranslationalAcceleration / SpatialAcceleration)": lambda: [
            plant.CalcBiasSpatialAcceleration(pc, kV, E, p3, W, W)
            if r
            else plant.CalcBiasTranslationalAcceleration(pc, kV, E, p, W, W)
            for E, r in frames
        ],
        "CalcMassMatrix": lambda: plant.CalcMassMatrix(pc),
        "CalcBiasTerm": lambda: plant.CalcBiasTerm(pc),
    }
    if not _is_decoupling(scenario):  # the baselines need y, J and M only
        del groups["bias accelerations (CalcBiasTranslationalAcceleration / SpatialAcceleration)"]
        del groups["CalcBiasTerm"]
    chosen, cumulative = [], {}
    for name, call in groups.items():
        chosen.append(call)

        def tick(k, calls=tuple(chosen)):
            plant.SetPositionsAndVelocities(pc, states[k & 1])
            for c in calls:
                c()

        cumulative[name] = _timed_us(tick, n=n, repeat=repeat, clock=time.thread_time)
    costs, previous = {}, 0.0
    for name, total in cumulative.items():
        costs[name], previous = total - previous, total
    return costs


#: Each law's compiled kernel, by module and name, for :func:`kernel_cost_us`.
_KERNELS = {
    "io_decoupling": ("ffsat_drake.io_decoupling", ("square_law_3", "general_law")),
    "gjm_rmrc": ("ffsat_drake.baselines", ("_rmrc_tick",)),
    "gjm_transpose": ("ffsat_drake.baselines", ("_transpose_tick",)),
    "joint_pd": ("ffsat_drake.baselines", ("_joint_pd_tick",)),
}


def kernel_cost_us(*, robot: str, law: str, n: int, repeat: int) -> dict:
    """The sampled update of the law on ``robot`` [us, this thread's CPU] as
    :func:`controller_evaluation_us` measures it, and again with the law's compiled kernel
    replaced by a stub that returns at once (the held values stay the last real tick's): the
    difference is what the kernel (its LAPACK and BLAS calls among the Drake calls) costs in
    the tick, where the caches hold the rest of the update too."""
    import importlib

    from ffsat_drake.builders import make_controller

    scenario = law_scenario(1.0, robot=robot, law=law)
    module_name, names = _KERNELS[law]
    module = importlib.import_module(module_name)
    controller = make_controller(scenario)
    measure = lambda: controller_evaluation_us(  # noqa: E731
        "sampled",
        n=n,
        repeat=repeat,
        robot=robot,
        controller=controller,
        clock=time.thread_time,
        scenario=scenario,
    )
    tick = measure()
    kept = {name: getattr(module, name) for name in names}

    def stub(*args):  # a passing status; the decoupling law's: cond = σ_min = 1
        if law != "io_decoupling":
            return 0
        args[-2][-2:] = 1.0  # result[..., cond, σ_min]
        return 1.0

    try:
        for name in names:
            setattr(module, name, stub)
        without = measure()
    finally:
        for name, kernel in kept.items():
            setattr(module, name, kernel)
    return {"tick": tick, "without_kernel": without, "kernel": tick - without}


def controller_evaluations(*, robot: str, n: int, repeat: int) -> dict:
    """Section 1 for one robot [us]: its controller, continuous and sampled, its Python
    stand-in in the sampled harness, and the pydrake calls alone."""
    out = {
        mode: controller_evaluation_us(mode, n=n, repeat=repeat, robot=robot)
        for mode in ("continuous", "sampled")
    }
    out["drake_calls"] = drake_calls_us(n=n, repeat=repeat, robot=robot)
    scenario = _scenario(1.0, robot=robot)
    k = sum(robot_sizes(scenario)["outputs"].values())
    stand_in = python_minimum(scenario, times=np.zeros(1), values=np.zeros((k, 1)))
    out["python_minimum"] = controller_evaluation_us(
        "sampled", n=n, repeat=repeat, robot=robot, controller=stand_in
    )
    return out


# ---------------------------------------------------------------------------------------------
# 4. The scipy baseline.


def scipy_baseline(*, mode: str, duration: float, repeat: int) -> dict:
    """The closed loop a user would write with the tests' numpy model of the paper
    (tests/paper_reference.py, the paper's coordinates) and scipy's solve_ivp (RK45, rtol 1e-9,
    atol 1e-12), for scenario 0 (no noise):

    - "continuous": the law inside the right-hand side, one solve_ivp over the run;
    - "sampled": the digital loop: at every 1 ms tick, read the state (plus the scenario's
      uniform noise, drawn with numpy), compute u (eqs. 36-37), add the torque noise, and
      integrate the tick at constant u with one solve_ivp per tick.

    Returns the cost per simulated second and the agreement of the end-effector path with the
    project's run of the same scenario and mode."""
    from scipy.integrate import solve_ivp

    sys.path.insert(0, str(ROOT / "tests"))
    import paper_reference as pr

    from ffsat_drake.plant import JOINT_NAMES
    from ffsat_drake.simulation import simulate

    scenario = _scenario(duration, mode, scenario_id=0)
    kp, kd = float(scenario.controller.kp), float(scenario.controller.kd)
    circle = scenario.robot.end_effectors[0].trajectory  # the paper's one end effector
    assert circle.normal == [0.0, 0.0, 1.0]  # v_cmd below: the circle in the XY plane
    r, w = circle.radius, circle.omega
    center = np.asarray(circle.center)
    h = scenario.controller.period
    rng = np.random.default_rng(scenario.seed)

    def v_cmd(t, q, qdot):  # eq. 39
        c, s = np.cos(w * t), np.sin(w * t)
        e = pr.end_effector_position(q) - (center + r * np.array([c, s, 0.0]))
        edot = pr.end_effector_jacobian(q) @ qdot - r * w * np.array([-s, c, 0.0])
        return -r * w * w * np.array([c, s, 0.0]) - kd * edot - kp * e

    def closed_loop(t, z):  # continuous: M, C, J computed once per evaluation
        q, qdot = z[:9], z[9:]
        M = pr.mass_matrix(q)
        Cqdot = pr.coriolis_matrix(q, qdot) @ qdot
        JMinv = np.linalg.solve(M, pr.end_effector_jacobian(q).T).T
        F = pr.end_effector_bias_acceleration(q, qdot) - JMinv @ Cqdot
        u = np.linalg.solve(JMinv[:, 6:], v_cmd(t, q, qdot) - F)
        return np.concatenate([qdot, np.linalg.solve(M, np.concatenate([np.zeros(6), u]) - Cqdot)])

    def sampled_loop(z0, ticks):
        z, nfev, path = z0, 0, []
        for k in range(ticks):
            t = k * h
            q, qdot = z[:9].copy(), z[9:].copy()
            if k % round(scenario.log_period / h) == 0:
                path.append(pr.end_effector_position(q))
            q[6:] += rng.uniform(-scenario.noise.delta_q, scenario.noise.delta_q, 3)
            qdot[6:] += rng.uniform(-scenario.noise.delta_v, scenario.noise.delta_v, 3)
            u, _ = pr.decoupling_torque(q, qdot, v_cmd(t, q, qdot))
            u = u + rng.uniform(-scenario.noise.delta_u, scenario.noise.delta_u, 3)
            tick = solve_ivp(
                lambda t, z, u=u: np.concatenate([z[9:], pr.forward_dynamics(z[:9], z[9:], u)]),
                (t, t + h),
                z,
                method="RK45",
                rtol=1e-9,
                atol=1e-12,
            )
            z, nfev = tick.y[:, -1], nfev + tick.nfev
        return np.array(path), nfev

    z0 = np.zeros(18)
    positions = scenario.robot.initial_joint_positions  # by joint name; not named: 0
    z0[6:9] = [positions.get(name, 0.0) for name in JOINT_NAMES]
    t_log = np.arange(0.0, duration - 1e-12, scenario.log_period)
    walls = []
    for _ in range(repeat):
        start = time.perf_counter()
        if mode == "continuous":
            solution = solve_ivp(
                closed_loop, (0.0, duration), z0, method="RK45", rtol=1e-9, atol=1e-12, t_eval=t_log
            )
            path, nfev = (
                np.array([pr.end_effector_position(q) for q in solution.y[:9].T]),
                (solution.nfev),
            )
        else:
            path, nfev = sampled_loop(z0, round(duration / h))
        walls.append(time.perf_counter() - start)
    reference = simulate(scenario)["y"][: len(path)]
    return {
        "per_sim_s": min(walls) / duration,
        "rhs_evaluations": int(nfev),
        "agreement_m": float(np.abs(path - reference).max()),
        "duration": duration,
    }


def simulate_per_sim_s(*, duration: float, repeat: int, controller: str, scenario_id: int):
    """simulate() (build, loop, post-processing) per simulated second [s/s]."""
    from ffsat_drake.simulation import simulate

    scenario = _scenario(duration, controller, scenario_id=scenario_id)
    walls = []
    for _ in range(repeat):
        start = time.perf_counter()
        simulate(scenario)
        walls.append(time.perf_counter() - start)
    return min(walls) / duration


# ---------------------------------------------------------------------------------------------
# 5. The runner. 6. Duration and memory.


def _machine_cpu() -> tuple[float, float]:
    """(busy, total) CPU time of the whole machine so far [s], from /proc/stat (Linux)."""
    try:
        fields = [float(x) for x in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    except (OSError, ValueError):
        return float("nan"), float("nan")
    idle = fields[3] + fields[4]  # idle, iowait
    ticks = os.sysconf("SC_CLK_TCK")
    return (sum(fields) - idle) / ticks, sum(fields) / ticks


def run_cli(args: list[str]) -> dict:
    """``python -m ffsat_drake.run ARGS --out TMP``: wall time; the simulation time of its
    scenarios (summary.csv's wall_time, summed); and how many cores the whole machine kept busy
    meanwhile (this run and everyone else's work)."""
    with tempfile.TemporaryDirectory(prefix="bench_speed_") as out:
        busy, total = _machine_cpu()
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "ffsat_drake.run", *args, "--out", out],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        wall = time.perf_counter() - start
        busy_after, total_after = _machine_cpu()
        with open(Path(out) / "summary.csv") as f:
            scenarios = sum(float(row["wall_time"]) for row in csv.DictReader(f))
    machine = (busy_after - busy) / (total_after - total) * os.cpu_count()
    return {"wall": wall, "scenarios": scenarios, "machine_busy": machine}


def _vm_kib(field: str) -> float:
    """A field of /proc/self/status (VmRSS, VmHWM) in KiB; NaN where there is none."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return float(line.split()[1])
    except OSError:
        pass
    return float("nan")


def child_simulate(duration: float) -> None:
    """In a fresh process: simulate scenario 6 for ``duration`` s; print wall, CPU and memory:
    ru_maxrss (the process's peak, pydrake's import included) and the peak while simulate()
    ran (VmHWM after resetting it through /proc/self/clear_refs, Linux)."""
    from ffsat_drake.simulation import simulate

    scenario = _scenario(duration)
    rss_before = _vm_kib("VmRSS")
    try:
        Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM to the current RSS
    except OSError:
        pass
    cpu, start = time.process_time(), time.perf_counter()
    results = simulate(scenario)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    arrays = sum(v.nbytes for v in results.values() if isinstance(v, np.ndarray))
    print(
        json.dumps(
            {
                "wall": wall,
                "cpu": cpu,
                "maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                "rss_before_mib": rss_before / 1024,
                "peak_during_mib": _vm_kib("VmHWM") / 1024,
                "results_mib": arrays / 2**20,
            }
        )
    )


def duration_scaling(durations, *, repeat: int) -> dict:
    """child_simulate() per duration, the durations interleaved ``repeat`` times (the least
    CPU kept), and the least-squares line CPU = a + b T through them (CPU time: less disturbed
    by other users than wall time)."""
    runs = {duration: [] for duration in durations}
    for _ in range(repeat):
        for duration in durations:
            child = subprocess.run(
                [sys.executable, __file__, "--child-simulate", str(duration)],
                check=True,
                capture_output=True,
                text=True,
            )
            runs[duration].append(json.loads(child.stdout.strip().splitlines()[-1]))
    out = {duration: min(r, key=lambda x: x["cpu"]) for duration, r in runs.items()}
    T = np.array(list(out))
    cpu = np.array([r["cpu"] for r in out.values()])
    slope, intercept = np.polyfit(T, cpu, 1)
    fit = {
        "slope": float(slope),
        "intercept": float(intercept),
        "max_residual": float(np.max(np.abs(cpu - (intercept + slope * T)) / cpu)),
    }
    return {"runs": out, "fit": fit}


# ---------------------------------------------------------------------------------------------
# Report.


def _fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}g}"


def _tasks_text(robot: str) -> str:
    """The robot's scenario-6 tasks in words: "position", "2 x position", "pose"."""
    kinds = [task.kind for task in _scenario(1.0, robot=robot).tasks()]
    return ", ".join(
        f"{kinds.count(k)} x {k}" if kinds.count(k) > 1 else k for k in dict.fromkeys(kinds)
    )


def _per_robot_lines(m: dict, verdict) -> list[str]:
    """The per-robot section (sections 1-3 for each robot of --robots) and its verdicts."""
    robots, aim = m["robots"], TARGETS["floor_ratio"]
    first = next(iter(robots.values()))["loop"]
    lines = [
        "## Per robot: each against its own C++-controller floor",
        "",
        f"Scenario {SCENARIO} of each shipped robot (`python -m ffsat_drake.run --robot NAME`, "
        f"`load_scenarios(robot=NAME)[{SCENARIO}]`: the same noise, seed and gains moved onto the "
        "robot). The controller evaluated on a standalone context as in 'One controller "
        "evaluation' (the robot's initial pose, all rates 0.01 and 0.02 alternating, the desired "
        "trajectory at t = 0); the Python stand-in and the plain calls make the robot's own "
        "plant queries (per position task: point position, translational Jacobian and bias; per "
        "pose task: pose, spatial Jacobian and bias; then M and C v).",
        "",
        "| robot | n | m | tasks | continuous [us] | sampled [us] | Python stand-in, sampled "
        "harness [us] | pydrake calls alone [us] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for robot, r in robots.items():
        c, lp = r["controller_us"], r["loop"]
        lines.append(
            f"| {robot} | {lp['n']} | {lp['m']} | {_tasks_text(robot)} | "
            f"{_fmt(c['continuous'])} | {_fmt(c['sampled'])} | {_fmt(c['python_minimum'])} | "
            f"{_fmt(c['drake_calls'])} |"
        )
    lines += [
        "",
        f"The loop ({m['loop_duration']:g} s simulated, AdvanceTo only, the minimum of "
        f"{len(first['floor']['walls'])} interleaved repeats per robot; each robot's FLOOR is the "
        "C++ stand-in replaying that robot's own commanded torques, n values through a ZOH at "
        "1 ms, reading its own estimated state and desired vector). Ratio and aim per row: that "
        f"row against its own robot's floor; the aim (<= {aim}x) is the default, sampled.",
        "",
        "| robot | n | m | controller | cost per simulated s [s] | real-time factor | floor "
        f"[s/s] | ratio to floor | integrator steps per s | <= {aim}x |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    ticks = []
    for robot, r in robots.items():
        lp = r["loop"]
        floor = lp["floor"]["per_sim_s"]
        for key, label in (
            ("sampled", "sampled 1 ms (default)"),
            ("continuous", "continuous"),
            ("python_minimum", "Python stand-in (pydrake calls only)"),
        ):
            if key not in lp:
                continue
            x = lp[key]
            ratio = x["per_sim_s"] / floor
            if key == "sampled":
                met = "met" if ratio <= aim else "NOT met"
            else:
                met = "n/a"
            runs = (
                ""
                if len(x["walls"]) == len(lp["floor"]["walls"])
                else (f" (min of {len(x['walls'])})")
            )
            lines.append(
                f"| {robot} | {lp['n']} | {lp['m']} | {label}{runs} | {_fmt(x['per_sim_s'])} | "
                f"{_fmt(x['rtf'])} | {_fmt(floor)} | {ratio:.2f} | {x['steps_per_s']:.0f} | "
                f"{met} |"
            )
        if "continuous" not in lp:
            lines.append(
                f"| {robot} | {lp['n']} | {lp['m']} | continuous: not measured (--quick) | | | "
                f"{_fmt(floor)} | | | n/a |"
            )
        ticks.append(
            f"- {robot}: the floor costs {_fmt(lp['floor_per_tick_us'])} us per tick, the aim "
            f"leaves {_fmt((aim - 1) * lp['floor_per_tick_us'])} us for the Python; the project's "
            f"Python adds {_fmt(lp['python_per_tick_us'])} us, the stand-in "
            f"{_fmt(lp['python_minimum_per_tick_us'])} us; the floor's final plant state differs "
            f"from the project's by {lp['floor']['state_difference']:.1e}."
        )
        if robot != "paper":  # the paper's verdict is the row above, as before
            ratio = lp["sampled"]["per_sim_s"] / floor
            verdict(
                f"project / own floor per simulated s, {robot} (n = {lp['n']}, m = {lp['m']}; "
                "sampled 1 ms, noise, logging)",
                ratio <= aim,
                f"{ratio:.2f}x (aim <= {aim}x)",
            )
    return [*lines, "", "Per 1 ms tick:", "", *ticks, ""]


def _laws_lines(m: dict, verdict) -> list[str]:
    """Every robot and law against its own floor (#30 point 6), the <= 2x aim, and what each
    law's pydrake calls cost."""
    aim, laws = TARGETS["law_floor_ratio"], m["laws"]
    lines = [
        "## Every robot and law against its own floor",
        "",
        f"Scenario {SCENARIO} of each robot with each law (`--laws`; a baseline with its default "
        "gains, as `--law NAME` runs it), each against the floor of its own run: the C++ "
        "stand-in replaying that robot's and law's commanded torques. Loops as above "
        f"({m['loop_duration']:g} s, the minimum of {2 * m['repeat']} interleaved repeats); "
        "per tick = per simulated s / 1000. Ratios in wall time and in this thread's CPU time "
        "(`time.thread_time`: without the time the loop waited for a core on the shared "
        f"machine); the aim (<= {aim}x) is checked on the CPU ratio. The stand-in makes only "
        "the law's pydrake calls (the decoupling law: per task position, Jacobian, bias; M, "
        "C v; the baselines: per task position and Jacobian, M).",
        "",
        "| robot | law | n | m | floor [us/tick] | project [us/tick] | ratio (wall) | ratio "
        f"(CPU) | stand-in ratio (CPU) | <= {aim}x |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    failed = []
    for key, r in laws.items():
        robot, law = key.split("/")
        if isinstance(r, str):
            lines.append(f"| {robot} | {law} | | | {r} | | | | | n/a |")
            continue
        lp = r["loop"]
        floor, project, stand_in = lp["floor"], lp["sampled"], lp["python_minimum"]
        cpu = project["cpu_per_sim_s"] / floor["cpu_per_sim_s"]
        ok = cpu <= aim
        if not ok:
            failed.append((key, cpu))
        lines.append(
            f"| {robot} | {law} | {lp['n']} | {lp['m']} | {_fmt(floor['per_sim_s'] * 1e3)} | "
            f"{_fmt(project['per_sim_s'] * 1e3)} | {project['per_sim_s'] / floor['per_sim_s']:.2f} "
            f"| {cpu:.2f} | {stand_in['cpu_per_sim_s'] / floor['cpu_per_sim_s']:.2f} | "
            f"{'met' if ok else 'NOT met'} |"
        )
    lines += [
        "",
        "What each pydrake call of a tick costs, in the order the controller makes them (us, "
        "CPU; one plant context whose state alternates, so that each call recomputes what it "
        "needs; each the increase over the calls before it: the frame positions pay the "
        "position kinematics, the bias accelerations the velocity kinematics), next to the "
        "whole sampled update in the harness of 'One controller evaluation' (CPU) and the "
        "share of its compiled kernel, measured as the update's cost with the kernel replaced "
        "by a stub (the kernel's LAPACK SVD and solves, among the Drake calls):",
        "",
        "| robot | law | " + " | ".join(_CALL_COLUMNS) + " | sum | the update (harness) | "
        "its compiled kernel in it |",
        "|---|---|" + "---|" * (len(_CALL_COLUMNS) + 3),
    ]
    for key, r in laws.items():
        if isinstance(r, str):
            continue
        robot, law = key.split("/")
        calls = r["calls"]
        cells = [
            _fmt(next(v for k, v in calls.items() if k.startswith(c)), 2)
            if any(k.startswith(c) for k in calls)
            else "-"
            for c in _CALL_COLUMNS
        ]
        k = r.get("kernel")
        kernel = f" {_fmt(k['tick'])} | {_fmt(k['kernel'])} |" if k else " | |"
        lines.append(
            f"| {robot} | {law} | {' | '.join(cells)} | {_fmt(sum(calls.values()))} |{kernel}"
        )
    text = "; ".join(f"{k} {x:.2f}x" for k, x in failed)
    verdict(
        f"every robot and law within {aim}x of its own floor (CPU time per simulated s)",
        not failed,
        f"{len(laws) - len(failed) - sum(isinstance(r, str) for r in laws.values())} of "
        f"{sum(not isinstance(r, str) for r in laws.values())} run"
        + (f"; above: {text}" if failed else ""),
    )
    return [*lines, ""]


#: The columns of the per-call table (prefixes of drake_call_costs' names).
_CALL_COLUMNS = (
    "SetPositionsAndVelocities",
    "frame positions",
    "Jacobians",
    "bias accelerations",
    "CalcMassMatrix",
    "CalcBiasTerm",
)


def report(m: dict, *, command: str, load_before: str, load_after: str) -> tuple[str, list[str]]:
    header, lines, verdicts = [], [], []

    def verdict(name, ok, text):
        verdicts.append(f"| {name} | {text} | {'met' if ok else 'NOT met'} |")

    robots = m["robots"]
    loggers = next(iter(robots.values()))["loop"]["loggers"]
    header += [
        "# Speed benchmark: the project against its C++ floor, scipy and itself",
        "",
        f"Measured {m['date']} by `{command}` (each number the minimum of {m['repeat']} repeats).",
        "",
        *machine_lines(load_before=load_before, load_after=load_after, packages=["scipy"]),
        f"- scenario {SCENARIO} (δ0 = 1e-2, δ1 = 1e-3, δu = 1e-2: every noise channel drawn at "
        f"1 ms), {loggers} loggers at 10 ms, the default integrator "
        "(config.default_simulator_config)",
        f"- robots (sections 1-3): {', '.join(robots)}"
        + ("" if "paper" in robots else "; the paper's robot not measured there (--robots)"),
        "",
    ]
    if "paper" in robots:
        c, lp = m["controller_us"], m["loop"]
        lines += [
            "## One controller evaluation",
            "",
            "| what | us per evaluation |",
            "|---|---|",
            f"| project, continuous (actuation output after an input change) | "
            f"{_fmt(c['continuous'])} |",
            f"| project, sampled (periodic update after an input change) | {_fmt(c['sampled'])} |",
            f"| the Python stand-in (the law's pydrake calls, no arithmetic), sampled harness | "
            f"{_fmt(c['python_minimum'])} |",
            "| the pydrake calls alone from plain Python (SetPositionsAndVelocities, 5 plant "
            f"queries) | {_fmt(c['drake_calls'])} |",
            "",
            f"The sampled evaluation costs {c['sampled'] / c['python_minimum']:.2f}x the stand-in "
            "that makes the same pydrake calls (both inputs read, the workspace, the hold's three "
            f"writes) and {c['sampled'] / c['drake_calls']:.2f}x the plant calls alone; the "
            "harness's EvalUniquePeriodicDiscreteUpdate also allocates the discrete values, which "
            "a Simulator does not.",
            "",
        ]
        ratio = lp["sampled"]["per_sim_s"] / lp["floor"]["per_sim_s"]
        lines += [
            f"## The loop ({m['loop_duration']:g} s simulated, AdvanceTo only, the minimum of "
            f"{len(lp['floor']['walls'])} interleaved repeats)",
            "",
            "| diagram | ms per simulated s | real-time factor | integrator steps per s | ratio "
            "to the floor |",
            "|---|---|---|---|---|",
        ]
        for key, label in (
            ("floor", "FLOOR: C++ stand-in replaying the torques, ZOH 1 ms"),
            ("python_minimum", "Python stand-in: the law's pydrake calls only, no arithmetic"),
            ("sampled", "project, sampled 1 ms (default)"),
            ("continuous", "project, continuous"),
        ):
            r = lp[key]
            lines.append(
                f"| {label} | {_fmt(r['per_sim_s'] * 1e3)} | {_fmt(r['rtf'])} | "
                f"{r['steps_per_s']:.0f} | {r['per_sim_s'] / lp['floor']['per_sim_s']:.2f} |"
            )
        lines += [
            "",
            f"Per 1 ms tick: the floor costs {_fmt(lp['floor_per_tick_us'])} us; the 1.5x target "
            f"leaves {_fmt(0.5 * lp['floor_per_tick_us'])} us per tick for all of the Python. "
            "The project's Python (the controller and its callbacks) adds "
            f"{_fmt(lp['python_per_tick_us'])} us; the Python stand-in, which only makes the "
            "pydrake calls the law needs (both inputs, SetPositionsAndVelocities, five plant "
            "queries, the hold), already adds "
            f"{_fmt(lp['python_minimum_per_tick_us'])} us. The floor's plant state after the "
            f"run differs from the project's by {lp['floor']['state_difference']:.1e} (the "
            "replay reproduces the trajectory: same steps, same events).",
            "",
        ]
        verdict(
            "project / floor per simulated s (sampled 1 ms, noise, logging)",
            ratio <= TARGETS["floor_ratio"],
            f"{ratio:.2f}x (target <= {TARGETS['floor_ratio']}x)",
        )
    lines += _per_robot_lines(m, verdict)
    if m.get("laws"):
        lines += _laws_lines(m, verdict)
    sc, ss = m["scipy"]["continuous"], m["scipy"]["sampled"]
    speedup = ss["per_sim_s"] / m["simulate"]["sampled"]
    speedup_c = sc["per_sim_s"] / m["simulate"]["continuous"]
    lines += [
        "## Against the scipy baseline",
        "",
        "The loop a user would otherwise write: `tests/paper_reference.py` (numpy, the paper's "
        "equations and coordinates) closed with the decoupling law and integrated by scipy's "
        "`solve_ivp` (RK45, rtol 1e-9, atol 1e-12), scenario 0. Continuous: the law inside the "
        f"right-hand side, {sc['duration']:g} s, {sc['rhs_evaluations']} right-hand-side "
        f"evaluations, path within {sc['agreement_m']:.1e} m of the project's continuous run. "
        "Sampled: at every 1 ms tick read the state, add the (numpy) noise, compute u, integrate "
        f"the tick with one solve_ivp, {ss['duration']:g} s, {ss['rhs_evaluations']} "
        f"evaluations, path within {ss['agreement_m']:.1e} m of the project's sampled run. "
        "Against `simulate()` (build, loop, post-processing).",
        "",
        "| run | s per simulated s | scipy / project |",
        "|---|---|---|",
        f"| scipy, continuous law | {_fmt(sc['per_sim_s'])} | |",
        f"| project, continuous law (scenario 0) | {_fmt(m['simulate']['continuous'])} | "
        f"{speedup_c:.1f}x |",
        f"| scipy, sampled 1 ms with noise draws | {_fmt(ss['per_sim_s'])} | |",
        f"| project, sampled 1 ms, noise, logging (scenario {SCENARIO}, the default) | "
        f"{_fmt(m['simulate']['sampled'])} | {speedup:.1f}x |",
        "",
    ]
    verdict(
        "faster than the scipy reference",
        speedup >= TARGETS["scipy_speedup"],
        f"{speedup:.1f}x sampled vs sampled (the default run); continuous vs continuous "
        f"{speedup_c:.1f}x (target >= {TARGETS['scipy_speedup']:g}x)",
    )
    r = m["runner"]
    lines += [
        "## The runner: start-up, 1 -> 2 processes, the full run",
        "",
        "`python -m ffsat_drake.run ... --out TMP` as a subprocess. 'scenarios' = the "
        "scenarios' own simulation time summed (summary.csv's wall_time); 'machine busy' = "
        f"cores the whole machine kept busy meanwhile (of {os.cpu_count()}; this run and anyone "
        "else's work).",
        "",
        "| command | wall [s] | scenarios [s] | machine busy [cores] |",
        "|---|---|---|---|",
    ]
    for label, key in (
        ("start-up: `--scenarios 0 1 --duration 0.01 --jobs 1`", "startup_jobs1"),
        ("start-up: `--scenarios 0 1 --duration 0.01 --jobs 2` (pool)", "startup_jobs2"),
        (f"`{r['even_args']} --jobs 1`", "even_jobs1"),
        (f"`{r['even_args']} --jobs 2`", "even_jobs2"),
        ("full default run (9 x 100 s, figures, --jobs 2)", "full_jobs2"),
        ("full run with `--jobs 1`", "full_jobs1"),
    ):
        if key in r:
            x = r[key]
            lines.append(
                f"| {label} | {x['wall']:.2f} | {x['scenarios']:.2f} | {x['machine_busy']:.2f} |"
            )
    even = r["even_jobs1"]["wall"] / r["even_jobs2"]["wall"]
    lines += [
        "",
        f"The pool's start-up costs {r['startup_jobs2']['wall'] - r['startup_jobs1']['wall']:.2f} "
        f"s over a serial run. The even workload gives {even:.2f}x from 1 to 2 processes"
        + (
            f"; the full run {r['full_jobs1']['wall'] / r['full_jobs2']['wall']:.2f}x, which "
            "cannot exceed 9/5 = 1.8x: 9 equal scenarios on 2 workers take 5 rounds against 9"
            if "full_jobs2" in r
            else ""
        )
        + ". The parent process also draws the figures while the workers run.",
        "",
    ]
    if "full_jobs2" in r:
        # Even at the floor's cost, 9 x 100 s on 2 workers is 5 rounds of one scenario's loop.
        bound = ""
        if "loop" in m:  # the paper's floor (not measured without "paper" in --robots)
            lp = m["loop"]
            floor_bound = 5 * 100.0 * lp["floor"]["per_sim_s"]
            bound = f"; the floor alone needs >= {floor_bound:.1f} s"
            lines += [
                f"Even a controller as cheap as the floor's could not finish the full run in less "
                f"than 5 rounds x 100 s x {_fmt(lp['floor']['per_sim_s'] * 1e3)} ms = "
                f"{floor_bound:.1f} s of loop alone on 2 perfectly parallel cores "
                f"({5 * 100.0 * lp['sampled']['per_sim_s']:.1f} s at the project's cost).",
                "",
            ]
        verdict(
            "full default nine-scenario run",
            r["full_jobs2"]["wall"] <= TARGETS["full_run"],
            f"{r['full_jobs2']['wall']:.1f} s (target <= {TARGETS['full_run']:g} s{bound})",
        )
    verdict(
        "--jobs 2 over --jobs 1",
        even >= TARGETS["jobs_speedup"],
        f"{even:.2f}x on {r['even_args']} (machine busy {r['even_jobs2']['machine_busy']:.2f} "
        "cores"
        + (
            f"; full run {r['full_jobs1']['wall'] / r['full_jobs2']['wall']:.2f}x, bound 1.8x"
            if "full_jobs2" in r
            else ""
        )
        + f"; target >= {TARGETS['jobs_speedup']}x)",
    )
    d, fit = m["durations"]["runs"], m["durations"]["fit"]
    first, last = min(d), max(d)
    rss_growth = d[last]["peak_during_mib"] - d[first]["peak_during_mib"]
    results_growth = d[last]["results_mib"] - d[first]["results_mib"]
    lines += [
        "## Duration and memory",
        "",
        f"`simulate()` of scenario {SCENARIO} (build, loop, post-processing) in a fresh child "
        "process per duration: `ru_maxrss` is the child's peak RSS, pydrake's import included; "
        "'peak in simulate' is the peak while simulate() ran (VmHWM, reset before it).",
        "",
        "| simulated [s] | wall [s] | CPU [s] | ms per simulated s | ru_maxrss [MiB] | RSS "
        "before [MiB] | peak in simulate [MiB] | result arrays [MiB] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k, v in d.items():
        lines.append(
            f"| {k:g} | {v['wall']:.2f} | {v['cpu']:.2f} | {v['wall'] / k * 1e3:.1f} | "
            f"{v['maxrss_mib']:.0f} | {v['rss_before_mib']:.0f} | {v['peak_during_mib']:.0f} | "
            f"{v['results_mib']:.1f} |"
        )
    lines += [
        "",
        f"Least squares: CPU = {fit['intercept']:.2f} s + {fit['slope'] * 1e3:.1f} ms x "
        f"(simulated s), largest residual {fit['max_residual'] * 100:.1f} % of the CPU time.",
        "",
    ]
    verdict(
        "cost linear in duration",
        fit["max_residual"] <= TARGETS["linearity"],
        f"CPU = {fit['intercept']:.2f} s + {fit['slope'] * 1e3:.1f} ms/s x T, largest residual "
        f"{fit['max_residual'] * 100:.1f} % over {', '.join(f'{k:g}' for k in d)} s (target: "
        f"within {TARGETS['linearity'] * 100:.0f} % of a line)",
    )
    verdict(
        "memory does not grow beyond the logs",
        rss_growth <= 3 * results_growth + 2.0,
        f"peak in simulate +{rss_growth:.1f} MiB from {first:g} to {last:g} s, the result "
        f"arrays +{results_growth:.1f} MiB (target: within 3x the arrays + 2 MiB: the logs and "
        "their copies only)",
    )
    targets = ["## Targets", "", "| target | measured | verdict |", "|---|---|---|", *verdicts]
    return "\n".join(header + targets + [""] + lines) + "\n", verdicts


def write_results(path: Path, text: str) -> None:
    """Writes ``text`` above the marker line of ``path``, keeping what is below it."""
    kept = "\n"
    if path.exists() and MARKER in path.read_text():
        kept = path.read_text().split(MARKER, 1)[1]
    path.write_text(text + "\n" + MARKER + kept)


def main(argv=None) -> int:
    from ffsat_drake.config.controllers import LAWS
    from ffsat_drake.config.files import ROBOTS

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short runs, no full run (~1.5 min)")
    parser.add_argument("--repeat", type=int, help="repeats per measurement (3; --quick: 2)")
    parser.add_argument(
        "--out", type=Path, default=RESULTS, help=f"the report to write ({RESULTS.name})"
    )
    parser.add_argument(
        "--robots",
        nargs="+",
        choices=list(ROBOTS),
        default=list(ROBOTS),
        metavar="NAME",
        help=f"the robots of sections 1-3, each against its own floor ({', '.join(ROBOTS)}; "
        "default all; 4-6 are the paper's robot's always)",
    )
    parser.add_argument(
        "--laws",
        nargs="+",
        choices=list(LAWS),
        default=list(LAWS),
        metavar="NAME",
        help=f"the laws measured on each robot against their own floor ({', '.join(LAWS)}; "
        "default all)",
    )
    parser.add_argument("--child-simulate", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child_simulate is not None:
        child_simulate(args.child_simulate)
        return 0
    repeat = args.repeat or (2 if args.quick else 3)
    load_before = load()
    m = {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "repeat": repeat,
        "loop_duration": 2.0 if args.quick else 10.0,
    }
    step = lambda text: print(f"[{time.strftime('%H:%M:%S')}] {text}", flush=True)  # noqa: E731
    step("controller evaluations")
    n = 2000 if args.quick else 5000
    robots = list(dict.fromkeys(args.robots))  # the order given, each once
    m["robots"] = {
        robot: {"controller_us": controller_evaluations(robot=robot, n=n, repeat=repeat + 2)}
        for robot in robots
    }
    # The headline ratio: twice the repeats (the loop is short, the machine noisy). The
    # continuous loop of the other robots (25-50x their floor) in the first ``repeat`` of them
    # (--quick: the first one only).
    for robot in robots:
        step(f"the loop and its floor: {robot}")
        m["robots"][robot]["loop"] = loop_and_floor(
            duration=m["loop_duration"],
            repeat=2 * repeat,
            robot=robot,
            continuous=None if robot == "paper" else (1 if args.quick else repeat),
        )
    m["laws"] = {}
    for robot in robots:
        for law in dict.fromkeys(args.laws):
            key = f"{robot}/{law}"
            scenario = law_scenario(m["loop_duration"], robot=robot, law=law)
            if isinstance(scenario, str):
                m["laws"][key] = scenario
                continue
            step(f"the loop and its floor: {key}")
            loop = (
                m["robots"][robot]["loop"]
                if law == "io_decoupling"
                else loop_and_floor(
                    duration=m["loop_duration"], repeat=2 * repeat, robot=robot, law=law
                )
            )
            calls = drake_call_costs(robot=robot, law=law, n=n, repeat=repeat + 2)
            kernel = kernel_cost_us(robot=robot, law=law, n=n, repeat=repeat + 2)
            m["laws"][key] = {"loop": loop, "calls": calls, "kernel": kernel}
    if "paper" in robots:  # the paper's sections, as before
        m["controller_us"] = m["robots"]["paper"]["controller_us"]
        m["loop"] = m["robots"]["paper"]["loop"]
    step("simulate() per simulated second")
    m["simulate"] = {
        "sampled": simulate_per_sim_s(
            duration=m["loop_duration"], repeat=repeat, controller="sampled", scenario_id=SCENARIO
        ),
        "continuous": simulate_per_sim_s(
            duration=m["loop_duration"], repeat=repeat, controller="continuous", scenario_id=0
        ),
    }
    step("scipy baselines")
    m["scipy"] = {
        "continuous": scipy_baseline(
            mode="continuous", duration=0.5 if args.quick else 2.0, repeat=max(1, repeat - 1)
        ),
        "sampled": scipy_baseline(mode="sampled", duration=0.1 if args.quick else 0.5, repeat=1),
    }
    durations = (5.0, 10.0, 20.0) if args.quick else (25.0, 50.0, 100.0)
    step(f"durations {durations}")
    m["durations"] = duration_scaling(durations, repeat=1 if args.quick else 3)
    step("the runner")
    # An even workload (8 scenarios on 2 workers: 4 rounds each), at the default 100 s.
    even = ["--scenarios", *map(str, range(4 if args.quick else 8))]
    even += ["--duration", "10" if args.quick else "100"]
    runner = {"even_args": " ".join(["--scenarios", even[1] + "-" + even[-3], *even[-2:]])}
    startup = ["--scenarios", "0", "1", "--duration", "0.01"]
    measured = {}
    for _ in range(repeat if args.quick else 2):  # alternated, the fastest kept
        for jobs in ("1", "2"):
            for key, cli in (("startup", startup), ("even", even)):
                measured.setdefault(f"{key}_jobs{jobs}", []).append(run_cli([*cli, "--jobs", jobs]))
    runner.update({key: min(x, key=lambda r: r["wall"]) for key, x in measured.items()})
    if not args.quick:
        step("the full default run, then with --jobs 1")
        runner["full_jobs2"] = run_cli([])
        runner["full_jobs1"] = run_cli(["--jobs", "1"])
    m["runner"] = runner
    command = "python benchmarks/bench_speed.py" + "".join(
        f" {a}" for a in (argv if argv is not None else sys.argv[1:])
    )
    text, verdicts = report(m, command=command, load_before=load_before, load_after=load())
    print()
    print("\n".join(["| target | measured | verdict |", "|---|---|---|", *verdicts]))
    write_results(args.out, text)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
