"""A run is identified by its model's content (``model_files``, ``campaigns.plan.run_key``): the
files a model pulls in, their digest, and a campaign that re-simulates when the model is edited
and resumes when it is only moved."""

from __future__ import annotations

import hashlib
import shutil
import textwrap
from pathlib import Path

import pytest
from sweep_helpers import read_rows
from sweep_helpers import run_sweep as _sweep

from ffsat_drake.campaigns.plan import run_key
from ffsat_drake.config import load_scenarios
from ffsat_drake.model_files import model_digest, model_files
from ffsat_drake.plant import default_model_file

EXAMPLE = Path(__file__).parents[1] / "examples" / "own_robot"


def _tree(root: Path) -> Path:
    """A model package: a top SDFormat file that includes another by ``package://`` and names
    meshes by a relative path, a ``file://`` URI and one that is missing; the included file
    names a mesh by ``model://`` and a URDF by a relative path, whose mesh is a ``filename``."""
    (root / "meshes").mkdir(parents=True)
    (root / "sub").mkdir()
    (root / "package.xml").write_text("<package><name>toy</name></package>")
    (root / "meshes" / "a.obj").write_text("v 0 0 0\n")
    (root / "meshes" / "b.obj").write_text("v 1 0 0\n")
    (root / "far.obj").write_text("v 2 0 0\n")
    (root / "robot.sdf").write_text(
        textwrap.dedent(f"""\
            <sdf version="1.9"><model name="m">
              <include><uri>package://toy/sub/arm.sdf</uri></include>
              <link name="l"><visual name="v"><geometry><mesh><uri>meshes/a.obj</uri></mesh>
              </geometry></visual>
              <visual name="w"><geometry><mesh><uri>file://{root / "far.obj"}</uri></mesh>
              </geometry></visual>
              <visual name="x"><geometry><mesh><uri>meshes/missing.obj</uri></mesh>
              </geometry></visual></link>
            </model></sdf>""")
    )
    (root / "sub" / "arm.sdf").write_text(
        '<sdf version="1.9"><model name="arm"><link name="k"><visual name="v"><geometry><mesh>'
        "<uri>model://toy/meshes/b.obj</uri></mesh></geometry></visual></link>"
        "<include><uri>hand.urdf</uri></include></model></sdf>"
    )
    (root / "sub" / "hand.urdf").write_text(
        '<robot name="hand"><link name="h"><visual><geometry>'
        '<mesh filename="package://toy/meshes/a.obj"/></geometry></visual></link></robot>'
    )
    return root / "robot.sdf"


def test_a_model_lists_every_file_it_pulls_in_once(tmp_path):
    top = _tree(tmp_path / "toy")
    root = top.parent
    assert model_files(top) == [
        top,
        root / "sub" / "arm.sdf",
        root / "meshes" / "a.obj",
        root / "far.obj",
        root / "meshes" / "missing.obj",
        root / "meshes" / "b.obj",
        root / "sub" / "hand.urdf",
    ]
    assert model_files(None) == model_files("") == [default_model_file()]  # it names no file


def test_the_paper_models_digest_is_its_bytes():
    """The digest's stated form, computed here independently: the file's index and length,
    then its bytes (so the shipped studies' keys do not move unless the model does)."""
    data = default_model_file().read_bytes()
    expected = hashlib.sha256(f"0:{len(data)}:".encode() + data).hexdigest()
    assert model_digest(None) == model_digest(default_model_file()) == expected


def test_the_digest_follows_every_files_bytes_and_not_their_place(tmp_path):
    top = _tree(tmp_path / "toy")
    before = model_digest(top)
    moved = shutil.copytree(top.parent, tmp_path / "elsewhere" / "toy")
    assert model_digest(moved / "robot.sdf") == before  # the same bytes in another folder
    for name in ("meshes/b.obj", "sub/hand.urdf", "far.obj"):  # included, nested, absolute
        path = top.parent / name
        original = path.read_bytes()
        path.write_bytes(original + b"# edited\n")
        assert model_digest(top) != before, name
        path.write_bytes(original)
        assert model_digest(top) == before, name
    (top.parent / "meshes" / "missing.obj").write_text("v 3 0 0\n")  # the missing one appears
    assert model_digest(top) != before


@pytest.mark.slow  # three short campaigns
def test_an_edited_model_is_simulated_again_and_a_moved_one_resumes(tmp_path, capsys):
    """The audit's stale result: a link's mass edited (60 -> 6 kg) after a campaign ran; the
    same campaign again must re-simulate, not reuse the old row. A copy of the unchanged model
    in another folder is the same run."""
    robot = shutil.copytree(EXAMPLE, tmp_path / "robot")
    config = robot / "own_robot.yaml"
    args = ["--config", config, "--scenarios", "0", "--seeds", "1", "--duration", "0.05"]
    out = tmp_path / "out"
    code, text, _ = _sweep(capsys, *args, "--out", out, "--no-figures", "--jobs", "1")
    assert code == 0 and "0 already in" in text
    urdf = robot / "arm4.urdf"
    original = urdf.read_text()
    urdf.write_text(original.replace('<mass value="60"/>', '<mass value="6"/>', 1))
    code, text, _ = _sweep(capsys, *args, "--out", out, "--no-figures", "--jobs", "1")
    assert code == 0 and "0 already in" in text and "1 to run" in text
    rows = read_rows(out / "campaign.csv")
    assert len({row["run_key"] for row in rows}) == 2
    assert rows[0]["rms_u"] != rows[1]["rms_u"]  # a 6 kg base needs other torques
    urdf.write_text(original)
    moved = shutil.copytree(robot, tmp_path / "moved")
    assert run_key(load_scenarios(moved / "own_robot.yaml")[0]) == run_key(
        load_scenarios(config)[0]
    )
    code, text, _ = _sweep(
        capsys, "--config", moved / "own_robot.yaml", *args[2:], "--out", out, "--no-figures",
        "--jobs", "1",
    )  # fmt: skip
    assert code == 0 and "1 already in" in text and "0 to run" in text
