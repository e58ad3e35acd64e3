"""``studies/disturbances/encoders_vs_table1.py``: the encoder study's errors against Table 1's
scenarios 4, 1, 5 and 2, on campaign files built here with a known answer (seeded log-normal errors
whose geometric means are chosen): the ratios, their intervals and where they match."""

import math
from pathlib import Path

import numpy as np
import pytest
from scripts import load_script

from ffsat_drake.campaigns.store import CAMPAIGN_FILE, CampaignWriter, run_columns

script = load_script("studies/disturbances/encoders_vs_table1.py")

SEEDS = 20
SPREAD = 0.1  # σ of log(error) within a point: ratios of 2 are far outside their intervals


def _write(folder: Path, rows: list[dict], paths=()) -> None:
    folder.mkdir()
    columns = run_columns(paths)
    writer = CampaignWriter(folder / CAMPAIGN_FILE, columns)
    for i, values in enumerate(rows):
        row = dict.fromkeys(columns, "")
        row.update(run_key=f"k{i}", seed_index=0, seed=i, scale=1.0, kp="-", kd="-",
                   delta_q=0.0, delta_v=0.0, delta_u=1e-3, duration=100.0, error="",
                   wall_time=1.0, cpu_time=1.0, worker="w")  # fmt: skip
        row.update(values)
        writer.write(row)
    writer.close()


def _errors(rng, gmean: float) -> np.ndarray:
    """SEEDS errors whose sample geometric mean is exactly ``gmean``."""
    logs = rng.normal(0.0, SPREAD, SEEDS)
    return np.exp(math.log(gmean) + logs - logs.mean())


@pytest.fixture
def folders(tmp_path):
    """A laws campaign (io_decoupling on scenarios 4 and 1 at 2e-4 and 2e-6 m, 5 and 2 at 4e-4
    and 8e-6 m, a baseline's rows that must be ignored) and an encoder study from 12 to 20
    bits: the error halves per bit down to a floor of 9e-5 m (so it equals scenario 4's at 16
    bits and never reaches scenario 1's), and the 12-bit point loses 5 of its runs."""
    rng = np.random.default_rng(16)
    laws = []
    for scenario, gmean in ((4, 2e-4), (1, 2e-6), (5, 4e-4), (2, 8e-6)):
        for law, scale in (("io_decoupling", 1.0), ("joint_pd", 7.0)):
            laws += [{"scenario": scenario, "law": law, "status": "ok", "rms_e_steady": float(e)}
                     for e in _errors(rng, scale * gmean)]  # fmt: skip
    _write(tmp_path / "laws", laws)
    encoders = []
    for bits in range(12, 21):
        gmean = max(2e-4 * 2.0 ** (16 - bits), 9e-5)
        errors = _errors(rng, gmean)
        for k, e in enumerate(errors):
            failed = bits == 12 and k < 5
            encoders.append({"scenario": 60, "law": "io_decoupling", script.TICKS: 2**bits,
                             "status": "failed" if failed else "ok",
                             "rms_e_steady": math.nan if failed else float(e)})  # fmt: skip
    _write(tmp_path / "encoders", encoders, [script.TICKS])
    return tmp_path / "encoders", tmp_path / "laws"


def test_ratios_and_the_resolution_that_matches(folders):
    encoders, laws = folders
    references = {s: script.reference_errors(laws, s) for s in script.REFERENCES}
    assert list(references) == [4, 1, 5, 2]
    assert [len(r) for r in references.values()] == [SEEDS] * 4  # io_decoupling rows only
    rows = script.comparison(script.encoder_errors(encoders), references)
    assert [r["bits"] for r in rows] == list(range(12, 21))
    assert (rows[0]["ok"], rows[0]["runs"]) == (SEEDS - 5, SEEDS)
    at_16 = rows[4]["to_4"]
    assert at_16["ratio"] == pytest.approx(1.0, rel=1e-12)  # equal geometric means by design
    assert at_16["ci_low"] < 1.0 < at_16["ci_high"]
    # Welch's interval on the logs: half-width about t(0.975, 38) x SPREAD x sqrt(2/20).
    assert math.log(at_16["ci_high"]) == pytest.approx(2.02 * SPREAD * math.sqrt(0.1), rel=0.3)
    assert rows[3]["to_4"]["ratio"] == pytest.approx(2.0, rel=1e-12)
    assert rows[3]["to_4"]["ci_low"] > 1.0  # 15 bits: significantly worse
    assert rows[-1]["to_4"]["ratio"] == pytest.approx(9e-5 / 2e-4, rel=1e-12)
    assert rows[-1]["to_1"]["ratio"] == pytest.approx(45.0, rel=1e-12)
    assert rows[-1]["to_5"]["ratio"] == pytest.approx(9e-5 / 4e-4, rel=1e-12)
    assert rows[-1]["to_2"]["ratio"] == pytest.approx(9e-5 / 8e-6, rel=1e-12)
    assert script.first_match(rows, 4)["bits"] == 16
    assert script.first_match(rows, 5)["bits"] == 15  # 4e-4 m: reached a bit sooner
    assert script.first_match(rows, 1) is None
    assert script.first_match(rows, 2) is None
    text = script.markdown(rows, references)
    assert "match scenario 4 from 16 bits" in text
    assert "do not match scenario 1 at any resolution studied; at 20 bits the ratio is 45 (" in text
    assert "match scenario 5 from 15 bits" in text


def test_a_match_must_hold_at_every_finer_resolution(folders):
    """A coarse point that happens to match does not count if a finer one does not."""
    row = {"to_4": {"ratio": 1.0, "ci_low": 0.8, "ci_high": 1.2}}
    worse = {"to_4": {"ratio": 2.0, "ci_low": 1.5, "ci_high": 2.5}}
    assert script.first_match([row, worse, row], 4) is row
    assert script.first_match([row, row, worse], 4) is None
    assert script.first_match([{"to_4": None}, row], 4) is row


def test_command_line(folders, capsys, tmp_path):
    encoders, laws = folders
    figure = tmp_path / "figure.png"
    assert script.main([str(encoders), str(laws), "--figure", str(figure)]) == 0
    assert "| 16 | 65536 | 20/20 | 1 (" in capsys.readouterr().out
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SystemExit) as info:
        script.main([str(tmp_path / "nowhere"), str(laws)])
    assert info.value.code == 2
    assert "nowhere: no campaign.csv there" in capsys.readouterr().err


def test_the_shipped_comparison_is_what_the_script_prints(capsys):
    """studies/disturbances/encoders/vs_table1.md (the README's table) is this script's output
    on the shipped encoder study and laws' comparison."""
    studies = Path(__file__).parents[1] / "studies"
    encoders = studies / "disturbances" / "encoders"
    assert script.main([str(encoders), str(studies / "laws")]) == 0
    assert capsys.readouterr().out == (encoders / "vs_table1.md").read_text()
