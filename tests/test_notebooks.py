"""Every notebook in notebooks/ runs headless from a clean kernel (nbclient, ipykernel), on a very
short run set through a cell injected after its ``parameters`` cell; and every notebook is
committed with its outputs stripped."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
SHIPPED_LAWS = NOTEBOOKS.parent / "studies" / "laws"  # the measured comparison (README)
SHIPPED_STUDIES = NOTEBOOKS.parent / "studies" / "disturbances"  # the measured studies (README)
STUDY_NAMES = ("encoders", "delay", "payload", "base_attitude", "base_rate")
NAMES = sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))
SHORT_DURATION = 1.0  # simulated seconds per run: the notebooks' code paths, not their numbers
CELL_TIMEOUT = 600  # [s] for one cell on a loaded 2-core machine


def test_notebooks_exist():
    assert {"reproduce_paper.ipynb", "explore.ipynb"} <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_outputs_are_stripped(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, cell.source[:60]


def _parameters_index(nb) -> int:
    [index] = [i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", [])]
    return index


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_executes(name, tmp_path):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nb.cells.insert(
        _parameters_index(nb) + 1,
        nbformat.v4.new_code_cell(
            f"DURATION = {SHORT_DURATION!r}\nJOBS = 2\nOUT_DIR = {str(tmp_path / 'out')!r}\n"
            f"FULL_CAMPAIGN = {str(SHIPPED_LAWS)!r}\n"  # read from anywhere (the kernel is in tmp)
            f"STUDIES = {str(SHIPPED_STUDIES)!r}"
        ),
    )
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},  # the kernel's working directory
    )
    client.execute()  # raises CellExecutionError, with the traceback, if a cell fails
    text = "\n".join(
        str(output.get("text", "")) + str(output.get("data", {}).get("text/markdown", ""))
        for cell in nb.cells
        if cell.cell_type == "code"
        for output in cell.outputs
    )
    if name == "reproduce_paper.ipynb":
        out = tmp_path / "out"
        assert len(list(out.glob("scenario_*.npz"))) == 9
        assert (out / "scenario_0.html").stat().st_size > 100_000
        assert "conclusions confirmed" in text and "**inconclusive**" in text
        # The diagram is drawn when Graphviz is there, and says why not otherwise.
        assert "<svg" in str(nb.cells) or "The diagram is not drawn here" in text
    if name == "explore.ipynb":
        assert "refused:" in text  # the unreachable circle is reported, not simulated
        assert "failed" not in text
    if name == "compare_laws.ipynb":
        assert "has the smallest steady RMS |e|" in text  # the comparison's statement per class
        assert "720 of 720 runs done" in text  # the shipped campaign, read in full
    if name == "capture.ipynb":  # the box caught in all four runs, at 5 deg/s, noise or not
        assert text.count("captured True") == 4, text
    if name == "disturbances.ipynb":
        assert "smallest stable velocity_cutoff: 516 rad/s" in text  # the model's bound
        assert "delay margin: 30.8 ms" in text  # 31.3 ms less half a period
        assert "payload 10.50 kg: eigenvalues of Γ [-0.0008" in text  # indefinite
        shipped = [s for s in STUDY_NAMES if (SHIPPED_STUDIES / s / "conclusion.md").exists()]
        assert "encoders" in shipped
        assert all(f"### {study}\n" in text for study in shipped)  # each one's table
        assert text.count("no study in") == len(STUDY_NAMES) - len(shipped)
        assert "differentiated rates match scenario 4 from" in text  # vs_table1.md
        assert "the loop stops tracking between 30 and 31 ms" in text  # delay/vs_prediction.md
        assert "the sensor part grows as σ" in text  # base_*/vs_prediction.md
    if name == "own_robot.ipynb":
        out = tmp_path / "out"
        assert len(list(out.glob("scenario_*.npz"))) == 9
        assert (out / "own_robot_scenario_0.html").stat().st_size > 100_000
        assert text.count("ModelError: ") == 2  # the two bad models are refused


# ---------------------------------------------------------------------------------------------
# The closing cell's verdicts (ffsat_drake.analysis.conclusions.paper_conclusions, which the
# notebook calls as ffsat_drake.extras.notebook.paper_conclusions), on synthetic results.

TABLE_1 = {  # id: (δ0, δ1, δu)
    0: (0, 0, 0),
    1: (1e-4, 1e-5, 0),
    2: (1e-4, 1e-5, 1e-3),
    3: (1e-4, 1e-5, 1e-2),
    4: (1e-2, 1e-3, 0),
    5: (1e-2, 1e-3, 1e-3),
    6: (1e-2, 1e-3, 1e-2),
    7: (0, 0, 1e-3),
    8: (0, 0, 1e-2),
}
#: The steady-window RMS |e − e_0| [m] of a 100 s run as the paper describes it: state noise of
#: 1e-2 (4-6) far above torque noise alone (7, 8), torque noise adding little to it (5, 6 ≈ 4),
#: the larger torque noise (8) 10x the smaller (7).
PAPER_LIKE = {0: 0, 1: 1e-6, 2: 1e-6, 3: 1.2e-6, 4: 2e-4, 5: 2e-4, 6: 2.2e-4, 7: 2e-6, 8: 2e-5}


def _synthetic(duration, noise_level, *, growing=()):
    """Results of the nine scenarios: e_0 decays at the paper's slow rate; scenario i adds a
    stationary random error of RMS ``noise_level[i]`` (growing linearly in time for ``growing``).
    Their metadata is a scenario as ``config.scenario_to_dict`` writes it (the nested form)."""
    import json

    import numpy as np

    rng = np.random.default_rng(0)
    t = np.arange(0.0, duration + 1e-9, 0.01)
    e0 = np.zeros((len(t), 3))
    e0[:, 0] = 0.11 * np.exp(-0.2008 * t)
    results = {}
    for i, (dq, dv, du) in TABLE_1.items():
        wobble = rng.standard_normal((len(t), 3)) / np.sqrt(3) * noise_level[i]
        if i in growing:
            wobble *= t[:, None] / duration * 4
        scenario = {
            "id": i,
            "duration": duration,
            "noise": {"delta_q": dq, "delta_v": dv, "delta_u": du},
            "controller": {"kp": 10.0, "kd": 50.0},
            "steady_fraction": 0.6,
        }
        meta = json.dumps({"scenario": scenario})
        results[i] = {"t": t, "e": e0 + wobble, "meta": np.array(meta)}
    return results


def _verdicts(results):
    from ffsat_drake.analysis import conclusions

    findings = conclusions.paper_conclusions(results)
    assert [f.claim for f in findings] == [
        "Scenario 0 (no noise) converges to the path",
        *(c.claim for c in conclusions.COMPARISONS[:2]),
        "Torque-noise errors are bounded: they neither vanish nor grow",
        conclusions.COMPARISONS[2].claim,
    ]
    return [f.verdict for f in findings]


def test_conclusion_verdicts():
    """In order: [converges, state_vs_torque, torque_large_vs_small, bounded, torque_on_state].
    From single runs a "greater" claim needs every A at least 3x every B, a "similar" one all
    of A and B within 2x."""
    from ffsat_drake.analysis import conclusions
    from ffsat_drake.extras import notebook as study

    assert study.paper_conclusions is conclusions.paper_conclusions  # the notebook's name
    C, N, U = conclusions.CONFIRMED, conclusions.NOT_CONFIRMED, conclusions.INCONCLUSIVE
    assert _verdicts(_synthetic(100.0, PAPER_LIKE)) == [C, C, C, C, C]
    # Too short to judge convergence and boundedness; the comparisons still hold.
    assert _verdicts(_synthetic(10.0, PAPER_LIKE)) == [U, C, C, U, C]
    # Torque noise as large as the state noise (and no growth with δu).
    flat = {**PAPER_LIKE, 7: 2e-4, 8: 2e-4}
    assert _verdicts(_synthetic(100.0, flat)) == [C, N, N, C, C]
    # Torque noise that grows within the run.
    assert _verdicts(_synthetic(100.0, PAPER_LIKE, growing={8}))[3] == N
    # Torque noise on top of large state noise that does matter: 6 is 10x 4.
    strong = {**PAPER_LIKE, 6: 2e-3}
    assert _verdicts(_synthetic(100.0, strong)) == [C, C, C, C, N]
    # Near the thresholds: 8 only 2.5x 7 is not clearly greater; 6 at 1.8x 4 is still similar.
    assert _verdicts(_synthetic(100.0, {**PAPER_LIKE, 8: 5e-6}))[2] == N
    assert _verdicts(_synthetic(100.0, {**PAPER_LIKE, 6: 3.6e-4}))[4] == C
    # Without the noiseless reference nothing can be said.
    no_reference = {i: r for i, r in _synthetic(100.0, PAPER_LIKE).items() if i}
    assert set(_verdicts(no_reference)) == {U}
    text = study.findings_markdown(conclusions.paper_conclusions(no_reference))
    assert text.count("- **inconclusive** — ") == 5 and "no noiseless scenario" in text
