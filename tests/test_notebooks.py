"""Every notebook in notebooks/ runs headless from a clean kernel (nbclient, ipykernel), on a very
short run set through a cell injected after its ``parameters`` cell; and every notebook is
committed with its outputs stripped."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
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
            f"DURATION = {SHORT_DURATION!r}\nJOBS = 2\nOUT_DIR = {str(tmp_path / 'out')!r}"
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


# ---------------------------------------------------------------------------------------------
# The closing cell's verdicts (ffsat_drake.study.paper_conclusions), on synthetic results.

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


def _synthetic(duration, noise_level, *, growing=()):
    """Results of the nine scenarios: e_0 decays at the paper's slow rate; scenario i adds a
    stationary random error of RMS ``noise_level[i]`` (growing linearly in time for ``growing``)."""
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
        scenario = {"delta_q": dq, "delta_v": dv, "delta_u": du, "kp": 10.0, "kd": 50.0}
        scenario["steady_fraction"] = 0.6
        meta = json.dumps({"scenario": scenario})
        results[i] = {"t": t, "e": e0 + wobble, "meta": np.array(meta)}
    return results


def _verdicts(results):
    from ffsat_drake import study

    return [f.verdict for f in study.paper_conclusions(results)]


def test_conclusion_verdicts():
    from ffsat_drake import study

    paper_like = {0: 0, 1: 1e-6, 2: 1e-6, 3: 1.2e-6, 4: 2e-4, 5: 2e-4, 6: 2.2e-4, 7: 2e-6, 8: 2e-5}
    C, N, P, U = study.CONFIRMED, study.NOT_CONFIRMED, study.PARTLY, study.INCONCLUSIVE
    assert _verdicts(_synthetic(100.0, paper_like)) == [C, C, C, C, C]
    # Too short to judge convergence and boundedness; the comparisons still hold.
    assert _verdicts(_synthetic(10.0, paper_like)) == [U, C, C, U, C]
    # Torque noise as large as the state noise; no growth with δu; torque noise that grows.
    flat = {**paper_like, 7: 2e-4, 8: 2e-4}
    assert _verdicts(_synthetic(100.0, flat)) == [C, N, N, C, C]
    assert _verdicts(_synthetic(100.0, paper_like, growing={8}))[3] == N
    # Torque noise that matters at the small state-noise level only (as in the Drake runs).
    partly = {**paper_like, 3: 1.2e-5}
    assert _verdicts(_synthetic(100.0, partly))[4] == P
    # Without the noiseless reference nothing can be said.
    no_reference = {i: r for i, r in _synthetic(100.0, paper_like).items() if i}
    assert set(_verdicts(no_reference)) == {U}
