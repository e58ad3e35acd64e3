"""A tumbling target in a scenario (issue #31): the ``target:`` and ``capture:`` fields, their
one-line refusals before anything runs, and the paper's scenarios untouched by them."""

import subprocess
import sys
from pathlib import Path

import pytest

from ffsat_drake.config import ConfigError, load_scenarios, scenario_to_dict, without_neutral
from ffsat_drake.target import default_target_file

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
        (
            TARGET + "  capture: {grasp: !Weld {position_tolerance: -1}}\n",
            "capture.grasp.position_tolerance = -1.0: must be a finite number > 0 [m]",
        ),
        (
            TARGET + "  capture: {grasp: !JawedGripper {}}\n",
            "capture.grasp = '!JawedGripper': the jawed gripper is not built yet; use !Weld",
        ),
        (
            TARGET + "  reaction_wheels: {axes: [[1, 0, 0]]}\n",
            "reaction_wheels.axes = [[1.0, 0.0, 0.0]]: detumbling with reaction wheels with a "
            "target is not built yet",
        ),
        (TARGET + "  measurement_delay: 2\n", "measurement_delay = 2: a measurement delay"),
    ],  # fmt: skip
    ids=[
        "file",
        "length",
        "nan",
        "step 0",
        "step large",
        "contact",
        "tolerance",
        "gripper",
        "wheels",
        "delay",
    ],  # fmt: skip
)
def test_a_bad_target_or_capture_field_is_one_error_naming_it(tmp_path, body, expected):
    with pytest.raises(ConfigError) as info:
        load_scenarios(_scenario_file(tmp_path, body))
    message = str(info.value)
    assert expected in message and "\n" not in message, message


def test_the_command_refuses_a_bad_target_in_one_line_exit_2(tmp_path):
    path = _scenario_file(tmp_path, f"  target: {{model_file: {BOX}, rpy: [0, 0]}}\n")
    done = subprocess.run(
        [sys.executable, "-m", "ffsat_drake.run", "--config", str(path), "--scenarios", "80",
         "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert done.returncode == 2 and done.stdout == "", done.stderr
    assert (
        done.stderr.count("\n") == 1
        and "target.rpy = [0.0, 0.0]: must be a list of 3" in done.stderr
    ), done.stderr
    assert not (tmp_path / "out").exists()
