"""The runner: diagram structure, the results contract, parallel and resumed runs, bad input,
interrupted and failed runs, and the paper's qualitative findings (section 7)."""

import json
import os
import signal
import subprocess
import sys

import numpy as np
import paper_reference
import pytest

from ffsat_drake import run as R
from ffsat_drake.results import load_results, scenario_of
from ffsat_drake.simulation import build_diagram

CONTRACT = {  # key -> shape, with K log samples (the README's list of what each .npz holds)
    "t": ("K",),
    "y": ("K", 3),
    "y_d": ("K", 3),
    "e": ("K", 3),
    "e_dot": ("K", 3),
    "q": ("K", 10),
    "v": ("K", 9),
    "euler_xyz": ("K", 3),
    "u_cmd": ("K", 3),
    "u": ("K", 3),
    "noise_q": ("K", 3),
    "noise_v": ("K", 3),
    "noise_u": ("K", 3),
    "com": ("K", 3),
    "momentum": ("K", 6),
    "cond_G": ("K",),
    "sigma_min_G": ("K",),
    "gjm_manipulability": ("K",),
    "gjm_min_singular_value": ("K",),
    "task_names": (3,),  # m outputs: the paper's one position task
    "joint_names": (3,),
}
FIGURES = ["fig_xy_trajectory.png", "fig_euler_angles.png", "fig_scenarios_overview.png"]


def _main(capsys, *args):
    code = R.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_diagram_structure(paper):
    built = build_diagram(paper[6])
    diagram, plant = built.diagram, built.plant
    names = {system.get_name() for system in diagram.GetSystems()}
    assert {
        "plant",
        "scene_graph",
        "controller",
        "measurement_noise",
        "torque_noise",
        "trajectory",
    } <= names
    # Every input port of every subsystem is connected (the diagram exports none).
    assert diagram.num_input_ports() == 0
    connected = {(system.get_name(), int(i)) for system, i in diagram.connection_map()}
    for system in diagram.GetSystems():
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            if system.get_name() == "plant" and port.get_name() != "actuation":
                continue  # the plant's optional force, contact and geometry inputs
            if system.get_name() == "scene_graph":
                continue  # the plant's geometry source is wired by AddMultibodyPlantSceneGraph
            assert (system.get_name(), i) in connected, (system.get_name(), port.get_name())
    nx = plant.num_multibody_states()
    assert built.controller.GetInputPort("estimated_state").size() == nx
    assert built.controller.GetOutputPort("actuation").size() == plant.num_actuators()
    assert diagram.GetSubsystemByName("measurement_noise").GetInputPort("signal").size() == nx


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("short")
    args = ["--scenarios", "0", "4", "--duration", "2", "--out", out, "--jobs", "2"]
    assert R.main([str(a) for a in args]) == 0
    return out


def test_contract_files(short_run):
    for scenario_id in (0, 4):
        results = load_results(short_run / f"scenario_{scenario_id}.npz")
        K = len(results["t"])
        assert K == 201  # 2 s logged every 10 ms, both ends included
        np.testing.assert_allclose(results["t"], np.arange(K) * 0.01, rtol=0, atol=1e-14)
        for key, shape in CONTRACT.items():
            expected = tuple(K if n == "K" else n for n in shape)
            assert results[key].shape == expected, key
        assert list(results["q_names"][:4]) == ["base_qw", "base_qx", "base_qy", "base_qz"]
        assert list(results["v_names"][-3:]) == ["joint1_w", "joint2_w", "joint3_w"]
        assert list(results["task_names"]) == ["end_effector/x", "end_effector/y", "end_effector/z"]
        assert list(results["joint_names"]) == ["joint1", "joint2", "joint3"]
        meta = json.loads(str(results["meta"]))
        assert meta["scenario"] == scenario_of(results)
        assert meta["scenario"]["id"] == scenario_id
        for key in ("seed", "duration", "steady_fraction"):
            assert key in meta["scenario"]
        for key in ("delta_q", "delta_v", "delta_u"):
            assert key in meta["scenario"]["noise"]
        for key in ("kp", "kd", "mode"):
            assert key in meta["scenario"]["controller"]
        assert meta["scenario"]["duration"] == 2.0
        assert {"drake", "numpy", "python", "ffsat_drake"} <= set(meta["versions"])
        np.testing.assert_array_equal(results["e"], results["y"] - results["y_d"])
        assert (short_run / f"fig_errors_scenario_{scenario_id}.png").stat().st_size > 10_000
    for name in FIGURES:
        assert (short_run / name).stat().st_size > 10_000
    rows = (short_run / "summary.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("scenario,status,delta_q,delta_v,delta_u,seed")
    assert "| 4 | ok | 0.01 | 0.001 | 0 | 1004 |" in (short_run / "summary.md").read_text()


def test_noise_logs_match_table_1(short_run):
    r0 = load_results(short_run / "scenario_0.npz")
    r4 = load_results(short_run / "scenario_4.npz")
    for key in ("noise_q", "noise_v", "noise_u"):
        np.testing.assert_array_equal(r0[key], 0.0)
    assert np.abs(r4["noise_q"]).max() <= 1e-2 and np.abs(r4["noise_q"]).max() > 0.9e-2
    assert np.abs(r4["noise_v"]).max() <= 1e-3 and np.abs(r4["noise_v"]).max() > 0.9e-3
    np.testing.assert_array_equal(r4["u"], r4["u_cmd"])  # δu = 0 passes exactly


def test_euler_and_conservation(short_run):
    """euler_xyz follows eq. (1) (checked by rebuilding R from the angles with the reference's
    elementary rotations against R from the quaternion); COM and momentum stay put."""
    r = load_results(short_run / "scenario_4.npz")
    for k in range(0, len(r["t"]), 20):
        w, x, y, z = r["q"][k, :4]
        R_WB = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        rebuilt = paper_reference.rotation_from_euler_xyz(*r["euler_xyz"][k])
        np.testing.assert_allclose(rebuilt, R_WB, rtol=0, atol=2e-10)
    assert np.abs(r["euler_xyz"]).max() > 1e-4  # the base does turn
    assert np.linalg.norm(r["com"] - r["com"][0], axis=1).max() < 5e-11  # measured 1.9e-12
    assert np.abs(r["momentum"] - r["momentum"][0]).max() < 2e-10  # measured 6.9e-12


def _arrays(path):
    results = load_results(path)
    results.pop("meta")
    return results


@pytest.mark.slow
def test_jobs_1_and_2_are_bit_identical(short_run, tmp_path, capsys):
    code, _, _ = _main(capsys, "--scenarios", 0, 4, "--duration", 2, "--out", tmp_path, "--jobs", 1)
    assert code == 0
    for scenario_id in (0, 4):
        one = _arrays(tmp_path / f"scenario_{scenario_id}.npz")
        two = _arrays(short_run / f"scenario_{scenario_id}.npz")
        assert one.keys() == two.keys()
        for key in one:
            np.testing.assert_array_equal(one[key], two[key], err_msg=key)


@pytest.mark.slow
def test_resume_skips_done_and_redoes_changed(tmp_path, capsys):
    args = ["--scenarios", 0, 7, "--duration", 1, "--out", tmp_path, "--jobs", 1]
    assert _main(capsys, *args)[0] == 0
    stamp = (tmp_path / "scenario_0.npz").stat().st_mtime_ns
    code, out, _ = _main(capsys, *args, "--resume")
    assert code == 0 and "2 run(s) planned: 2 already in" in out and "] scenario" not in out
    assert (tmp_path / "scenario_0.npz").stat().st_mtime_ns == stamp
    summary = (tmp_path / "summary.md").read_text()
    assert "| 0 | resumed |" in summary and "| 7 | resumed |" in summary
    # A changed configuration (here the seed) is redone, not resumed.
    code, out, _ = _main(capsys, *args, "--resume", "--seed", 5)
    assert code == 0 and "0 already in" in out and out.count(": ok") == 2
    assert (tmp_path / "scenario_0.npz").stat().st_mtime_ns != stamp
    assert (
        json.loads(str(load_results(tmp_path / "scenario_7.npz")["meta"]))["scenario"]["seed"] == 5
    )
    # Back to the first configuration: scenario_0.npz now holds the seed-5 run, so the first
    # run's row alone does not resume it (the file's run key is compared too).
    code, out, _ = _main(capsys, *args, "--resume")
    assert code == 0 and "0 already in" in out and out.count(": ok") == 2


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scenarios", "42"], "no scenario with id 42"),
        (["--scenarios", "x"], "invalid int value: 'x'"),
        (["--duration", "-1"], "duration = -1.0"),
        (["--duration", "0"], "duration = 0.0"),
        (["--duration", "abc"], "invalid float value: 'abc'"),
        (["--duration", "nan"], "duration = nan"),
        (["--controller", "pid"], "argument --controller: invalid choice: 'pid'"),
        (["--jobs", "0"], "--jobs must be a positive integer, got 0"),
        (["--config", "/nonexistent/file.yaml"], "/nonexistent/file.yaml"),
        (["--out", "/dev/null/sub"], "--out '/dev/null/sub' is not a writable folder"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, message, tmp_path, capsys):
    if "--out" not in args:
        args = [*args, "--out", str(tmp_path / "out")]
    code, out, err = _main(capsys, *args)
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_bad_yaml_and_unreachable_path(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenario_0: {delta_q: [1, 2}\n")
    code, _, err = _main(capsys, "--config", bad, "--out", tmp_path / "out")
    assert code == 2 and "bad.yaml" in err and "not valid YAML" in err
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("scenario_0: {gain: 3}\n")
    code, _, err = _main(capsys, "--config", unknown, "--out", tmp_path / "out")
    assert code == 2 and "unknown key 'gain'" in err
    old = tmp_path / "old.yaml"  # the top-level trajectory of before the end effectors
    old.write_text("scenario_0: {trajectory: {radius: 0.25}}\n")
    code, _, err = _main(capsys, "--config", old, "--out", tmp_path / "out")
    assert code == 2 and "it moved: write robot: {end_effectors: [{frame: end_effector" in err
    far = tmp_path / "far.yaml"
    far.write_text("scenario_0: {robot: {end_effectors: [{trajectory: {radius: 1.5}}]}}\n")
    code, _, err = _main(capsys, "--config", far, "--scenarios", 0, "--out", tmp_path / "out")
    assert code == 2 and "the desired path of 'end_effector' reaches" in err, err
    assert "beyond its reach 3.000 m" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_cli_subprocess_bad_input_has_no_traceback(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "ffsat_drake.run", "--duration", "-3", "--out", tmp_path],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "python -m ffsat_drake.run: error: scenario_0: duration = -3.0: must be a finite "
        "number > 0 [s] and <= 1e+06"
    ]


@pytest.mark.slow
def test_failed_scenario_is_recorded_and_the_rest_kept(tmp_path, capsys):
    config = tmp_path / "singular.yaml"
    # cond(Ḡ) ~ 10 at the start
    config.write_text("scenario_9: {controller: {max_condition_number: 2.0}}\n")
    out = tmp_path / "out"
    code, stdout, _ = _main(
        capsys, "--config", config, "--scenarios", 0, 9, "--duration", 1, "--out", out
    )
    assert code == 1
    assert (out / "scenario_0.npz").exists() and not (out / "scenario_9.npz").exists()
    summary = (out / "summary.md").read_text()
    assert "| 9 | failed |" in summary and "SingularityError" in summary
    assert "| 0 | ok |" in summary


@pytest.mark.slow
def test_interrupted_run_keeps_what_finished(tmp_path, wait_for, interruptible):
    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-m", "ffsat_drake.run", "--scenarios", "0", "1", "2"]
        + ["--duration", "3", "--jobs", "1", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # Interrupt once the first scenario is on disk (written atomically: complete once it exists),
    # while the other two still have 6 simulated seconds to go.
    wait_for(lambda: (out / "scenario_0.npz").exists(), process, what="scenario_0.npz")
    os.kill(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    results = load_results(out / "scenario_0.npz")
    assert len(results["t"]) == 301
    summary = (out / "summary.md").read_text()
    assert "| 0 | ok |" in summary and "| 2 | interrupted |" in summary
    assert not list(out.glob(".*.tmp"))  # no half-written files left behind


@pytest.mark.slow
def test_papers_findings(tmp_path):
    """Section 7 on a shortened run (30 s, steady window t >= 18 s): state noise of δ0 = 1e-2
    moves the end effector away from the noiseless run far more than δ0 = 1e-4 or torque noise
    alone; the larger torque noise (8) more than the smaller (7); scenario 0 converges.

    The deviation of scenario i is RMS(e_i - e_0) over the steady window: the runs share their
    initial state, so the difference removes the common transient and leaves the noise's effect.
    Margins: the torque-noise response lives mostly in the slow closed-loop mode (pole -0.2/s,
    τ = 5 s), so a 12 s window holds few independent samples and the ratios move by ~2x from
    window to window. Measured on the default 100 s run (same seeds), d4 / max(d1, d7, d8) is
    5.7 over [18, 30] s and 7.3-10.6 over later windows, d8 / d7 is 9-15: 3x leaves room for that
    spread while still failing if state noise were not clearly the worst.
    """
    ids = [0, 1, 4, 7, 8]
    args = ["--scenarios", *ids, "--duration", 30, "--out", tmp_path, "--jobs", 2]
    assert R.main([str(a) for a in args]) == 0
    r = {i: load_results(tmp_path / f"scenario_{i}.npz") for i in ids}
    steady = r[0]["t"] >= 18.0

    def deviation(i):
        d = (r[i]["e"] - r[0]["e"])[steady]
        return np.sqrt(np.mean(np.sum(d * d, axis=1)))

    d = {i: deviation(i) for i in ids[1:]}
    assert d[4] > 3 * max(d[1], d[7], d[8]), d
    assert d[8] > 3 * d[7], d
    e0 = np.linalg.norm(r[0]["e"], axis=1)
    assert e0[-1] < 0.01 * e0[0] and np.all(np.diff(e0[steady]) < 0)
    # summary.md closes with the paper's comparisons from these rows, and says that a steady
    # window from 18 s still holds part of the transient.
    summary = (tmp_path / "summary.md").read_text()
    conclusions = summary.split("\n## The paper's conclusions\n\n")[1]
    assert "large state noise (scenario 4) against torque noise alone (scenarios 7, 8)" in summary
    assert "Note: the steady window starts at 18 s" in conclusions
