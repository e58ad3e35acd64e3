"""A tumbling target in a scenario (issue #31): the ``target:`` and ``capture:`` fields, their
one-line refusals before anything runs, and the paper's scenarios untouched by them."""

import csv
import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from ffsat_drake.analysis.metrics import CAPTURE_METRICS, METRICS, capture_summary, summarize
from ffsat_drake.builders import make_robot_plant
from ffsat_drake.capture import DETUMBLE, HOLD_STEPS, MISSED, add_capture_plant
from ffsat_drake.capture_parts import check_target_reach, missed_grasp, robot_state_selection
from ffsat_drake.config import (
    Capture,
    ConfigError,
    IoDecoupling,
    Scenario,
    Target,
    TargetSensor,
    Weld,
    load_scenarios,
    scenario_to_dict,
    without_neutral,
)
from ffsat_drake.simulation import build_diagram, simulate
from ffsat_drake.target import default_target_file
from ffsat_drake.trajectory import UnreachableTrajectoryError

ROOT = Path(__file__).parents[1]
BOX = str(default_target_file())


def _scenario_file(tmp_path, body: str) -> Path:
    path = tmp_path / "capture.yaml"
    path.write_text("scenario_80:\n  duration: 1\n" + body, encoding="utf-8")
    return path


def test_the_paper_scenarios_run_keys_leave_the_new_fields_out():
    """A scenario without a target holds both new fields at their neutral value: the run key's
    data (``without_neutral``) has neither, so no shipped study's key changes."""
    for scenario in load_scenarios().values():
        data = without_neutral(scenario_to_dict(scenario))
        assert "target" not in data and "capture" not in data
        assert not scenario.target.present


def test_a_target_scenario_loads_with_the_issues_names(tmp_path):
    path = _scenario_file(
        tmp_path,
        f"""  target:
    model_file: {BOX}
    position: [2.2, 0.0, 0.0]
    angular_velocity: [0.02, 0.0, 0.05]
  capture:
    grasp: !Weld {{position_tolerance: 0.004, velocity_tolerance: 0.003}}
    contact: hydroelastic
""",
    )
    scenario = load_scenarios(path)[80]
    assert scenario.target.present and scenario.target.angular_velocity == [0.02, 0.0, 0.05]
    assert scenario.capture.grasp.position_tolerance == 0.004
    assert scenario.capture.contact == "hydroelastic" and scenario.capture.time_step == 1e-3
    assert "target" in without_neutral(scenario_to_dict(scenario))


def test_a_relative_target_file_is_relative_to_the_scenario_file(tmp_path):
    (tmp_path / "box.sdf").write_text(Path(BOX).read_text(encoding="utf-8"), encoding="utf-8")
    path = _scenario_file(tmp_path, "  target: {model_file: box.sdf}\n")
    assert load_scenarios(path)[80].target.model_file == str((tmp_path / "box.sdf").resolve())


TARGET = f"  target: {{model_file: {BOX}}}\n"


@pytest.mark.parametrize(
    "body, expected",
    [
        ("  target: {model_file: nowhere.sdf}\n", "target.model_file = "),
        (
            f"  target: {{model_file: {BOX}, angular_velocity: [0.1, 0.2]}}\n",
            "target.angular_velocity = [0.1, 0.2]: must be a list of 3 finite numbers [rad/s]",
        ),
        (f"  target: {{model_file: {BOX}, position: [.nan, 0, 0]}}\n", "target.position = "),
        (TARGET + "  capture: {time_step: 0}\n", "capture.time_step = 0.0: must be"),
        (TARGET + "  capture: {time_step: 0.5}\n", "capture.time_step = 0.5: must be"),
        (TARGET + "  capture: {contact: soft}\n", "capture.contact = 'soft': must be one of"),
        (TARGET + "  capture: {end: hold}\n", "capture.end = 'hold': must be one of"),
        (
            TARGET + "  capture: {grasp: !Weld {position_tolerance: -1}}\n",
            "capture.grasp.position_tolerance = -1.0: must be a finite number > 0 [m]",
        ),
        (
            TARGET + "  capture: {grasp: !JawedGripper {}}\n",
            "capture.grasp = '!JawedGripper': the jawed gripper is not built yet; use !Weld",
        ),
        (TARGET + "  measurement_delay: 2\n", "measurement_delay = 2: a measurement delay"),
        (
            TARGET + "  thrusters: {positions: [[-0.25, 0.2, 0], [-0.25, -0.2, 0], [0.25, 0.2, 0],"
            " [0.25, -0.2, 0], [0, -0.25, 0.2], [0, -0.25, -0.2], [0, 0.25, 0.2], [0, 0.25, -0.2],"
            " [0.2, 0, -0.25], [-0.2, 0, -0.25], [0.2, 0, 0.25], [-0.2, 0, 0.25]], directions:"
            " [[1, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 1, 0], [0, -1, 0],"
            " [0, -1, 0], [0, 0, 1], [0, 0, 1], [0, 0, -1], [0, 0, -1]]}\n  base_task: pose\n",
            "detumbling with thrusters with a target is not built yet",
        ),
    ],  # fmt: skip
    ids=[
        "file",
        "length",
        "nan",
        "step 0",
        "step large",
        "contact",
        "end",
        "tolerance",
        "gripper",
        "delay",
        "thrusters",
    ],  # fmt: skip
)
def test_a_bad_target_or_capture_field_is_one_error_naming_it(tmp_path, body, expected):
    with pytest.raises(ConfigError) as info:
        load_scenarios(_scenario_file(tmp_path, body))
    message = str(info.value)
    assert expected in message and "\n" not in message, message


def _run(path: Path, *, out: Path) -> subprocess.CompletedProcess:
    """``python -m ffsat_drake.run`` on scenario 80 of the file ``path``, into ``out``."""
    command = [sys.executable, "-m", "ffsat_drake.run", "--config", str(path),
               "--scenarios", "80", "--out", str(out)]  # fmt: skip
    return subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=ROOT)


def test_the_command_refuses_a_bad_target_in_one_line_exit_2(tmp_path):
    path = _scenario_file(tmp_path, f"  target: {{model_file: {BOX}, rpy: [0, 0]}}\n")
    done = _run(path, out=tmp_path / "out")
    assert done.returncode == 2 and done.stdout == "", done.stderr
    assert (
        done.stderr.count("\n") == 1
        and "target.rpy = [0.0, 0.0]: must be a list of 3" in done.stderr
    ), done.stderr
    assert not (tmp_path / "out").exists()


# --- The parts, through simulate ------------------------------------------------------------


def _near_end_effector(offset, *, duration, time_step=1e-3, **target):
    """A scenario whose box starts with its handle ``offset`` [m] (world) from the paper arm's
    end effector and its axes along the end effector's, tracked with a fast critically damped
    loop (kp = 100, kd = 20: ω = 10 rad/s), so the capture takes under a second."""
    scenario = Scenario()
    plant = make_robot_plant(scenario)
    X_WE = plant.GetFrameByName("end_effector").CalcPoseInWorld(plant.CreateDefaultContext())
    R_WE = X_WE.rotation()
    # p_TH = (-0.25, 0, 0) m in the box's frame (models/target_box.sdf): T = E's axes.
    p_WT = X_WE.translation() + R_WE.matrix() @ [0.25, 0.0, 0.0] + np.asarray(offset)
    return dataclasses.replace(
        scenario,
        id=80,
        duration=duration,
        controller=IoDecoupling(kp=100.0, kd=20.0),
        capture=Capture(time_step=time_step),
        target=Target(
            model_file=BOX,
            position=p_WT.tolist(),
            rpy=R_WE.ToRollPitchYaw().vector().tolist(),
            **target,
        ),
    )


def test_a_scenario_without_a_target_builds_the_diagram_it_always_did():
    built = build_diagram(Scenario(duration=1.0))
    names = {system.get_name() for system in built.diagram.GetSystems()}
    assert not names & {"robot_state", "target_predictor", "capture_phase", "contact_force"}
    assert built.plant.time_step() == 0.0 and built.monitors == [] and built.capture is None


def test_the_controller_reads_the_robots_share_of_the_state_in_the_robots_order():
    """The selection from the plant with the object gives the state of a plant of the robot
    alone (the controller's model): the same names in the same order."""
    scenario = _near_end_effector([0.0, 0.3, 0.0], duration=0.1)
    built = build_diagram(scenario)
    plant, robot = built.plant, make_robot_plant(scenario)
    names = np.array(plant.GetStateNames(add_model_instance_prefix=False))
    D = robot_state_selection(plant, built.capture.target_body)
    selected = [names[np.flatnonzero(row)[0]] for row in D]
    assert (D.sum(axis=1) == 1).all()
    assert selected == robot.GetStateNames(add_model_instance_prefix=False)
    assert built.plant.time_step() == scenario.capture.time_step


def _prediction_error(time_step: float) -> np.ndarray:
    """The predicted grapple origin (logged y_d) minus the simulated object's, (K, 3), sampled
    every plant step over 0.2 s of the issue's tumble, the handle out of reach (no grasp)."""
    scenario = _near_end_effector(
        [0.0, 0.3, 0.0], duration=0.2, time_step=time_step,
        velocity=[0.01, 0.0, 0.0], angular_velocity=[0.02, 0.0, 0.05],
    )  # fmt: skip
    scenario.log_period = time_step
    results = simulate(scenario)
    assert np.isnan(results["capture_event"]).all() and (results["phase"] == 0).all()
    plant = make_capture_plant_for_test()
    context, H = plant.CreateDefaultContext(), plant.GetFrameByName("handle")
    p_WH = []
    for q, v in zip(results["q"], results["v"], strict=True):
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        p_WH.append(H.CalcPoseInWorld(context).translation())
    # The discrete plant's logged state at sample k + 1 is its state at the step's start,
    # t_k (measured: without rotation the two agree to 7e-15 m): compare them so.
    return results["y_d"][1:-1] - np.array(p_WH)[2:]


def make_capture_plant_for_test():
    builder = DiagramBuilder()
    return add_capture_plant(builder).plant


def test_the_noiseless_prediction_follows_the_simulated_object():
    """The torque-free prediction (TargetPredictor, exact to DOP853's 1e-13) against the
    object as the discrete SAP plant moves it: their difference is the plant's first-order
    integration error, halving with the step (measured: 3.4e-9 m at 1 ms, 1.7e-9 m at
    0.5 ms); extrapolated to a zero step (Richardson, 2 e(h/2) - e(h)), the prediction is
    the simulated object's motion to 1e-9 m over the approach."""
    coarse, fine = _prediction_error(1e-3), _prediction_error(5e-4)[1::2]
    n = min(len(coarse), len(fine))
    coarse, fine = coarse[:n], fine[:n]
    assert np.abs(coarse).max() < 1e-8
    assert np.abs(coarse).max() / np.abs(fine).max() == pytest.approx(2.0, rel=0.05)
    assert np.abs(2 * fine - coarse).max() <= 1e-9


def _grapple_errors(results) -> np.ndarray:
    """(|p_EH| [m], |v_EH| [m/s]) at every logged sample, from the logged state."""
    built = add_capture_plant(DiagramBuilder())
    plant, grasp = built.plant, built.grasp
    context = plant.CreateDefaultContext()
    errors = []
    for q, v in zip(results["q"], results["v"], strict=True):
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        errors.append(grasp.errors(context))
    return np.array(errors)


#: The weld's momentum residual allowed through a grasp, as a fraction of the object's
#: angular momentum: the issue's figure for the largest gap the default tolerance lets the
#: weld close (5 mm at a 1 ms step: about 4e-4, capture.py measured 3.7e-4), rounded up.
GRASP_MOMENTUM_RESIDUAL = 5e-4


def test_a_slow_tumble_is_caught_through_simulate_and_the_stack_keeps_its_momentum():
    """The box 1 cm from the end effector, tumbling at 0.02 rad/s: the arm closes the gap on
    the predicted grapple frame, the monitor switches the weld on within the tolerances, the
    phase goes approach -> grasp -> detumble, the weld holds the handle, no contact force acts
    (the weld is no contact), and the stack's angular momentum (logged ``momentum``: robot
    and object, about their centre of mass) changes through the grasp by less than
    :data:`GRASP_MOMENTUM_RESIDUAL` of the object's (measured 1.2e-4)."""
    scenario = _near_end_effector([0.0, 0.01, 0.0], duration=0.7,
                                  angular_velocity=[0.0, 0.0, 0.02])  # fmt: skip
    results = simulate(scenario)
    t_grasp, gap, speed = results["capture_event"]
    weld = scenario.capture.grasp
    assert 0 < t_grasp < scenario.duration
    assert gap <= weld.position_tolerance and speed <= weld.velocity_tolerance
    phase, t = results["phase"], results["t"]
    assert set(np.unique(phase)) == {0.0, 1.0, 2.0} and (np.diff(phase) >= 0).all()
    assert t[phase > 0][0] == pytest.approx(t_grasp, abs=scenario.log_period)
    errors = _grapple_errors(results)
    before, held = np.flatnonzero(phase == 0)[-1], np.flatnonzero(phase == 2)
    assert (errors[: before + 1, 0] > weld.position_tolerance / 10).all()  # it was apart
    # then held: SAP halves the weld's residual every step, so 2 x HOLD_STEPS steps after the
    # switch the closing speed (~0.04 m/s: the 0.6 mm gap over a few steps) is down ~1e-6
    late = held[t[held] >= t_grasp + 2 * HOLD_STEPS * scenario.capture.time_step]
    assert errors[held, 0].max() < 1e-6 and errors[late, 1].max() < 1e-6
    assert results["contact_force"].shape == (len(t), 3)
    assert (results["contact_force"] == 0).all()
    L = results["momentum"][:, :3]
    L_object = np.linalg.norm(L[0])  # the robot starts at rest: all of it is the object's
    change = np.abs(L[held[:5]] - L[before]).max() / L_object
    assert change < GRASP_MOMENTUM_RESIDUAL, change
    summary = summarize(results, steady_fraction=scenario.steady_fraction)
    assert summary["captured"] == 1.0 and summary["capture_time"] == t_grasp
    assert summary["capture_speed"] == speed and summary["peak_contact_force"] == 0.0
    omega_end = results["v"][-1, :3]  # the base's ω_WB: the first free body's velocities
    assert summary["final_stack_rate"] == pytest.approx(np.degrees(np.linalg.norm(omega_end)))


def test_a_missed_grasp_says_so_in_status_and_error_and_its_columns_stay_honest():
    """The slow tumble of the test above with a velocity tolerance (0.1 mm/s) the approach does
    not meet in 0.7 s: the campaign's evaluation gives status ``missed``, an error that says
    how near it came (the closest gap and the slowest relative speed within the position
    tolerance, both against the gap and speed recomputed from the logged state), and the
    metrics ``captured`` 0, ``capture_time`` and ``capture_speed`` NaN."""
    from ffsat_drake.campaigns.executors import evaluate

    h = 1e-3
    scenario = _near_end_effector([0.0, 0.01, 0.0], duration=0.7,
                                  angular_velocity=[0.0, 0.0, 0.02])  # fmt: skip
    weld = Weld(position_tolerance=2e-3, velocity_tolerance=1e-4)
    scenario = dataclasses.replace(scenario, capture=Capture(grasp=weld, time_step=h))
    scenario.log_period = h  # every step logged: the monitor's view, one step late
    report = evaluate(scenario, 7, keep_results=True)
    assert report["status"] == MISSED
    metrics = report["metrics"]
    assert metrics["captured"] == 0.0
    assert np.isnan(metrics["capture_time"]) and np.isnan(metrics["capture_speed"])
    t, gap, speed, slowest = report["results"]["capture_closest"]
    errors = _grapple_errors(report["results"])
    # The monitor also sees the last step's state, which the log does not: the gap can only be
    # smaller, by at most one step's relative motion.
    assert 0 <= errors[:, 0].min() - gap <= h * errors[:, 1].max()
    within = errors[:, 0] <= weld.position_tolerance
    assert within.any() and weld.velocity_tolerance < slowest <= errors[within, 1].min()
    assert report["error"] == (
        f"no grasp by t = 0.7 s: closest gap {gap:.3g} m (at t = {t:.4g} s), relative speed "
        f"{speed:.3g} m/s there; the slowest within 0.002 m was {slowest:.3g} m/s (tolerances "
        "0.002 m, 0.0001 m/s)"
    )


def test_a_run_may_end_once_the_grasp_holds():
    """``capture.end: grasp``: the slow tumble's run ends one log period after the hold; its
    arrays are the full run's up to there, sample for sample, the last phase is detumbling and
    the summary says captured. Without a grasp (an unmeetable tolerance) it runs to its
    duration and is missed."""
    full = _near_end_effector([0.0, 0.01, 0.0], duration=0.75, angular_velocity=[0.0, 0.0, 0.02])
    short = dataclasses.replace(full, capture=dataclasses.replace(full.capture, end="grasp"))
    a, b = simulate(full), simulate(short)
    t_grasp = b["capture_event"][0]
    assert np.array_equal(a["capture_event"], b["capture_event"]) and t_grasp < 0.7
    hold = t_grasp + HOLD_STEPS * full.capture.time_step
    assert hold <= b["t"][-1] <= hold + full.log_period + 1e-9  # ended at hold + log_period
    n = len(b["t"])
    assert n < len(a["t"]) and b["phase"][-1] == DETUMBLE
    for key in ("t", "q", "v", "phase", "y_d"):
        assert np.array_equal(a[key][:n], b[key]), key
    assert summarize(b, steady_fraction=full.steady_fraction)["captured"] == 1.0
    never = dataclasses.replace(
        short, duration=0.2, capture=dataclasses.replace(short.capture, grasp=Weld(1e-6, 1e-6))
    )
    results = simulate(never)
    assert results["t"][-1] == pytest.approx(0.2) and missed_grasp(never, results)


def test_a_targets_run_key_holds_its_models_content_not_its_path(tmp_path):
    """Two copies of the box in two folders give one run key (a study's folder resumes
    wherever the repository lies); a changed model gives another; ``capture.end`` at its
    neutral "duration" is left out of the key."""
    from ffsat_drake.campaigns.plan import run_key

    text = Path(BOX).read_text(encoding="utf-8")
    keys = []
    for name, content in (("a", text), ("b", text), ("c", text.replace("<mass>20<", "<mass>21<"))):
        (tmp_path / name).mkdir()
        (tmp_path / name / "box.sdf").write_text(content, encoding="utf-8")
        scenario = _near_end_effector([0.0, 0.0, 0.0], duration=0.5)
        scenario.target.model_file = str(tmp_path / name / "box.sdf")
        keys.append(run_key(scenario))
    assert keys[0] == keys[1] != keys[2]
    finer = dataclasses.replace(scenario, capture=Capture(time_step=5e-4))
    assert "end" not in without_neutral(scenario_to_dict(finer))["capture"]
    ending = dataclasses.replace(scenario, capture=Capture(time_step=5e-4, end="grasp"))
    assert without_neutral(scenario_to_dict(ending))["capture"]["end"] == "grasp"


def test_run_reports_a_missed_grasp_in_its_summary_and_exits_1(tmp_path):
    """``run`` on a box 5 cm off for 0.3 s (too short to close the gap): the progress line and
    summary.csv say ``missed`` with the error, the arrays are saved, and the command exits 1
    (not every run ok), as for a failed run."""
    scenario = _near_end_effector([0.0, 0.05, 0.0], duration=0.3)
    path = _scenario_file(
        tmp_path,
        "  controller: !IoDecoupling {kp: 100.0, kd: 20.0}\n"
        f"  target: {{model_file: {BOX}, position: {scenario.target.position}, "
        f"rpy: {scenario.target.rpy}}}\n",
    )
    path.write_text(path.read_text(encoding="utf-8").replace("duration: 1", "duration: 0.3"))
    out = tmp_path / "out"
    done = _run(path, out=out)
    assert done.returncode == 1, done.stderr
    assert "scenario 80: missed" in done.stdout and "no grasp by t = 0.3 s" in done.stdout
    (row,) = list(csv.DictReader((out / "summary.csv").open(encoding="utf-8")))
    assert row["status"] == MISSED and row["error"].startswith("no grasp by t = 0.3 s")
    assert (out / "scenario_80.npz").is_file()


def test_a_weld_switched_on_too_late_to_hold_is_missed_and_a_held_one_is_not():
    """``missed_grasp`` on hand-made logs: a switch whose hold (ten steps later) the run's end
    cuts off is missed; the same switch held at the end is not; a run without a target is
    never missed."""
    scenario = _near_end_effector([0.0, 0.0, 0.0], duration=0.5)
    results = {"t": np.array([0.0, 0.5]), "capture_event": np.array([0.495, 1e-3, 1e-3]),
               "phase": np.array([0.0, 1.0]), "capture_closest": np.full(4, np.nan)}  # fmt: skip
    assert missed_grasp(scenario, results) == (
        "the weld was switched on at t = 0.495 s, less than 10 plant steps before the run's "
        "end at 0.5 s: not held yet"
    )
    assert missed_grasp(scenario, {**results, "phase": np.array([0.0, 2.0])}) is None
    assert missed_grasp(Scenario(), {"t": np.array([0.0, 1.0])}) is None


def test_the_statistics_count_a_missed_grasp_as_measured():
    """A campaign's statistics read a missed run's metrics (``captured`` 0) beside the held
    runs' (1): the success rate is the mean over both, not over the held ones alone; the
    ``failed`` column counts the missed run (not ok), and a resumed folder does not redo it."""
    from ffsat_drake.analysis.metrics import metrics_of
    from ffsat_drake.campaigns.plan import Run
    from ffsat_drake.campaigns.report import campaign_statistics
    from ffsat_drake.campaigns.store import DONE_STATUSES, row_of

    scenario = _near_end_effector([0.0, 0.0, 0.0], duration=0.5)
    runs = [
        Run(key=f"k{i}", scenario=dataclasses.replace(scenario, seed=s), seed_index=i,
            scale=1.0, kp="100", kd="20")
        for i, s in enumerate((5, 6, 7))
    ]  # fmt: skip
    metrics = metrics_of(wheels=False, target=True)
    reports = [{"status": status, "metrics": {**dict.fromkeys(metrics, 1.0), "captured": held},
                "error": "", "wall_time": 1.0, "cpu_time": 1.0, "worker": "fake:1"}
               for status, held in (("ok", 1.0), ("ok", 1.0), (MISSED, 0.0))]  # fmt: skip
    rows = [row_of(run, report) for run, report in zip(runs, reports, strict=True)]
    (captured,) = [s for s in campaign_statistics(runs, rows) if s["metric"] == "captured"]
    assert captured["count"] == 3 and captured["mean"] == pytest.approx(2 / 3)
    assert captured["ok"] == 2 and captured["failed"] == 1
    assert MISSED in DONE_STATUSES


# --- The summary columns --------------------------------------------------------------------


def _capture_results(event, phase_end: float) -> dict:
    """Hand-made logs of a run with a target: three samples."""
    return {
        "capture_event": np.array(event, dtype=float),
        "phase": np.array([0.0, 1.0, phase_end]),
        "contact_force": np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [1.0, 0.0, 0.0]]),
        "v": np.array([[0.0] * 9, [0.0] * 9, [0.0, 0.0, 0.01, *[0.5] * 6]]),
        "v_names": np.array(["base_wx", "base_wy", "base_wz"] + [f"other_{i}" for i in range(6)]),
        "t": np.array([0.0, 0.5, 1.0]),
        "detumble_threshold": np.array(0.01),
    }


def test_the_capture_columns_read_the_event_the_phase_and_the_force():
    held = capture_summary(_capture_results([0.5, 1e-3, 2e-3], 2.0))
    assert held == {
        "captured": 1.0,
        "capture_time": 0.5,
        "capture_speed": 2e-3,
        "peak_contact_force": 5.0,  # |(3, 4, 0)|
        "final_stack_rate": pytest.approx(0.01 * 180 / np.pi),  # 0.01 rad/s in deg/s
        "detumble_time": pytest.approx(np.nan, nan_ok=True),  # 0.57 deg/s: not detumbled
        "peak_base_rate": pytest.approx(0.01 * 180 / np.pi),
    }
    assert capture_summary(_capture_results([0.5, 1e-3, 2e-3], 1.0))["captured"] == 0.0
    missed = capture_summary(_capture_results([np.nan] * 3, 0.0))
    assert missed["captured"] == 0.0 and np.isnan(missed["capture_time"])
    assert set(held) == set(CAPTURE_METRICS) and not set(CAPTURE_METRICS) & set(METRICS)


def test_the_target_sensors_noise_has_its_stated_level_and_follows_the_seed():
    """``target.sensor``'s noise (logged, measured minus true): position σ as set, within
    three standard errors of a sample standard deviation (σ sqrt(1 / (2 N))) over N draws, and
    the same draws for the same seed."""
    sigma, period = 1e-3, 2e-3
    scenario = _near_end_effector(
        [0.0, 0.3, 0.0], duration=0.15,
        sensor=TargetSensor(position_noise=sigma, period=period),
    )  # fmt: skip
    scenario.log_period = 2 * period  # one draw per sample, away from the draws' edges
    results = simulate(scenario)
    noise = results["noise_target"][1:, 4:7]  # p_WT's three coordinates
    n = noise.size
    assert abs(noise.std() / sigma - 1) < 3 * np.sqrt(1 / (2 * n))
    assert (results["noise_target"][:, 7:] == 0).all()  # no twist noise asked for
    again = simulate(scenario)
    assert np.array_equal(again["noise_target"], results["noise_target"])


def test_a_target_the_arm_cannot_reach_in_the_run_is_refused_in_one_line(tmp_path):
    """The box drifting away from 5 m out (the arm's reach is 3 m from its mount): refused
    by ``run`` before anything is simulated; the same box drifting in within the run is not
    refused (``capture_parts.check_target_reach``)."""
    away = "velocity: [0.1, 0.0, 0.0]"
    path = _scenario_file(tmp_path, f"  target: {{model_file: {BOX}, position: [5.0, 0.0, 0.0], "
                                    f"{away}}}\n")  # fmt: skip
    done = _run(path, out=tmp_path / "out")
    assert done.returncode == 2 and done.stdout == "", done.stderr
    assert done.stderr.count("\n") == 1, done.stderr
    assert "target: its grapple frame 'handle' comes no nearer than" in done.stderr
    toward = dataclasses.replace(
        load_scenarios(path)[80],
        duration=30.0,
        target=Target(model_file=BOX, position=[5.0, 0.0, 0.0], velocity=[-0.1, 0.0, 0.0]),
    )
    check_target_reach(
        toward, margin=0.05
    )  # within 2.95 m of the mount once x < 3.13 m: after 16 s
    with pytest.raises(UnreachableTrajectoryError):
        check_target_reach(dataclasses.replace(toward, duration=10.0), margin=0.05)


def test_hydroelastic_contact_runs_and_without_contact_changes_nothing():
    """``capture.contact: hydroelastic`` builds and runs; the paper's robot has no collision
    geometry, so no pair is in contact and the run is the point-contact run, bit for bit
    (the contact force is zero in both)."""
    point = _near_end_effector([0.0, 0.3, 0.0], duration=0.05)
    hydroelastic = dataclasses.replace(point, capture=Capture(contact="hydroelastic"))
    a, b = simulate(point), simulate(hydroelastic)
    assert np.array_equal(a["q"], b["q"]) and np.array_equal(a["v"], b["v"])
    assert (a["contact_force"] == 0).all() and (b["contact_force"] == 0).all()


@pytest.mark.parametrize(
    "fields, expected",
    [
        (f"model_file: {BOX}, grapple_frame: knob", "has no grapple_frame 'knob'"),
        (f"model_file: {BOX}, body: lump", "has no body 'lump'"),
        (f"model_file: {ROOT / 'README.md'}", "cannot load target model_file"),
    ],
    ids=["frame", "body", "not a model"],
)
def test_a_target_model_without_its_body_or_frame_is_refused_in_one_line(
    tmp_path, fields, expected
):
    path = _scenario_file(tmp_path, f"  target: {{{fields}}}\n")
    done = _run(path, out=tmp_path / "out")
    assert done.returncode == 2 and done.stdout == "", done.stderr
    assert done.stderr.count("\n") == 1 and expected in done.stderr, done.stderr


def test_only_a_campaign_with_a_target_has_the_capture_columns():
    """campaign.csv: the paper's runs keep :data:`RUN_COLUMNS` (the shipped studies resume);
    runs with a target have the capture metrics after the others, in the rows and statistics."""
    from ffsat_drake.analysis.metrics import metrics_of
    from ffsat_drake.campaigns.plan import Run
    from ffsat_drake.campaigns.report import campaign_statistics
    from ffsat_drake.campaigns.store import RUN_COLUMNS, campaign_columns, row_of

    scenario = _near_end_effector([0.0, 0.0, 0.0], duration=0.5)
    runs = [
        Run(key=f"k{i}", scenario=dataclasses.replace(scenario, seed=s), seed_index=i,
            scale=1.0, kp="100", kd="20")
        for i, s in enumerate((5, 6))
    ]  # fmt: skip
    paper = [dataclasses.replace(run, scenario=Scenario()) for run in runs]
    assert campaign_columns(paper) == RUN_COLUMNS
    columns = campaign_columns(runs)
    assert [c for c in columns if c not in CAPTURE_METRICS] == RUN_COLUMNS
    at = columns.index(list(METRICS)[-1]) + 1
    assert columns[at : at + len(CAPTURE_METRICS)] == list(CAPTURE_METRICS)
    metrics = metrics_of(wheels=False, target=True)
    reports = [{"status": "ok", "metrics": {m: 1.0 + run.seed_index for m in metrics},
                "error": "", "wall_time": 1.0, "cpu_time": 1.0, "worker": "fake:1"}
               for run in runs]  # fmt: skip
    rows = [row_of(run, report) for run, report in zip(runs, reports, strict=True)]
    assert all(list(row) == columns for row in rows)
    stats = [s for s in campaign_statistics(runs, rows) if s["metric"] in CAPTURE_METRICS]
    assert len(stats) == len(CAPTURE_METRICS) and all(s["mean"] == 1.5 for s in stats)


def test_the_first_command_reads_the_object_as_measured_at_t0():
    """The controller's first tick (its initialization update, which the discrete plant's first
    step applies) sees the grapple frame where it is: the tracking error it computes at t = 0
    equals the logged y - y_d there (the end effector against the handle, 1 cm apart), not a
    distance to a predictor state not yet latched (3.08 m: the world's origin)."""
    scenario = _near_end_effector([0.0, 0.01, 0.0], duration=0.01)
    results = simulate(scenario)
    first = results["e_controller"][0, :3]
    assert np.linalg.norm(first) == pytest.approx(0.01, rel=1e-9)
    np.testing.assert_allclose(first, results["e"][0, :3], rtol=0, atol=1e-12)
