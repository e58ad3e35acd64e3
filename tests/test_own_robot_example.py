"""The README's "bring your own robot" example (examples/own_robot/) runs as the README says:
its command exits 0 and writes a run of the example's robot (arm4.urdf: 4 joints, one 3-output
position task), and all nine scenarios of its file pass the checks done before any simulation."""

from pathlib import Path

import pytest

from ffsat_drake import run
from ffsat_drake.config import load_scenarios
from ffsat_drake.results import load_results
from ffsat_drake.simulation import check_scenario

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "own_robot"
CONFIG = EXAMPLE / "own_robot.yaml"


@pytest.mark.slow  # ~4-9 s, most of it the figures the command writes
def test_example_command_runs(tmp_path):
    # The README's command, in this process, with a short run of one scenario.
    argv = ["--config", str(CONFIG), "--duration", "0.5", "--scenarios", "0", "--jobs", "1"]
    assert run.main([*argv, "--out", str(tmp_path)]) == 0
    results = load_results(tmp_path / "scenario_0.npz")
    assert results["e"].shape[1] == 3
    assert results["task_names"].tolist() == ["gripper/x", "gripper/y", "gripper/z"]
    assert results["joint_names"].tolist() == ["yaw", "pitch1", "pitch2", "pitch3"]
    assert results["u"].shape[1] == 4
    assert (tmp_path / "summary.md").is_file()


def test_example_scenarios_pass_the_checks():
    scenarios = load_scenarios(config_file=CONFIG)
    assert sorted(scenarios) == list(range(9))
    for scenario in scenarios.values():
        assert Path(scenario.robot.model_file) == EXAMPLE / "arm4.urdf"
        assert scenario.robot.base_body == "bus"
        assert scenario.controller.null_space == "damp_joints"
        check_scenario(scenario)  # raises if the model, the joints or the path do not fit
