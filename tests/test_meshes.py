"""The 3D page embeds only mesh files inside the model's tree (``animation.check_meshes``): a
model whose visual names a symlink to a file elsewhere (here a temporary file standing for
``/etc/shadow``), or an OBJ whose material library lies elsewhere, is refused before anything
is simulated, with one line and exit 2; a mesh in the model's folder is embedded; a folder the
user allows (``--allow-mesh-dir``) is accepted."""

from __future__ import annotations

import base64
import dataclasses
import os
import re

import msgpack
import pytest

from ffsat_drake import animation
from ffsat_drake import run as R
from ffsat_drake.plant import default_model_file

TRIANGLE = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n"
SECRET = "root:$6$not-a-real-hash:19000:0:99999:7:::"


def _model_with_mesh(folder, mesh_name: str = "logo.obj"):
    """A copy of the paper's model in ``folder`` with one more visual on link1: the mesh
    ``mesh_name`` (relative to the model file)."""
    folder.mkdir(parents=True, exist_ok=True)
    text = default_model_file().read_text()
    visual = (
        '<visual name="logo"><geometry><mesh><uri>'
        f"{mesh_name}</uri></mesh></geometry></visual>\n    </link>"
    )
    head, link1, tail = text.partition('<link name="link1">')
    body, end, rest = tail.partition("</link>")
    assert end, "the paper's model has a link1"
    path = folder / "robot.sdf"
    path.write_text(head + link1 + body + visual + rest)
    return path


@pytest.fixture
def outside(tmp_path):
    """A file outside the model's tree, standing for /etc/shadow (a valid OBJ: only the check
    may stop it, not the parser)."""
    secret = tmp_path / "etc" / "shadow.obj"
    secret.parent.mkdir()
    secret.write_text(TRIANGLE + f"# {SECRET}\n")
    return secret


def _scenario(paper, model):
    return dataclasses.replace(
        paper[0], duration=0.05, robot=dataclasses.replace(paper[0].robot, model_file=str(model))
    )


def test_a_mesh_in_the_models_folder_is_embedded(paper, tmp_path):
    model = _model_with_mesh(tmp_path / "model")
    (tmp_path / "model" / "logo.obj").write_text(TRIANGLE)
    scenario = _scenario(paper, model)
    assert animation.check_meshes(scenario) == [(tmp_path / "model" / "logo.obj").resolve()]
    page = animation.record_animation(scenario, tmp_path / "page.html")
    assert "f 1 2 3" in _embedded(page)


def test_a_symlink_out_of_the_tree_is_refused(paper, tmp_path, outside):
    model = _model_with_mesh(tmp_path / "model")
    os.symlink(outside, tmp_path / "model" / "logo.obj")
    scenario = _scenario(paper, model)
    with pytest.raises(animation.MeshOutsideModelError, match="shadow.obj"):
        animation.check_meshes(scenario)
    with pytest.raises(animation.MeshOutsideModelError):  # the library refuses it too
        animation.record_animation(scenario, tmp_path / "page.html")
    assert not (tmp_path / "page.html").exists()
    # Allowed by the user: accepted.
    assert animation.check_meshes(scenario, [outside.parent]) == [outside.resolve()]


def test_a_material_library_out_of_the_tree_is_refused(paper, tmp_path, outside):
    model = _model_with_mesh(tmp_path / "model")
    (outside.parent / "paint.mtl").write_text(f"newmtl paint\nmap_Kd {outside}\n")
    (tmp_path / "model" / "logo.obj").write_text("mtllib ../etc/paint.mtl\n" + TRIANGLE)
    with pytest.raises(animation.MeshOutsideModelError, match="paint.mtl"):
        animation.check_meshes(_scenario(paper, model))


def test_cli_refuses_before_simulating_with_one_line(paper, tmp_path, outside, capsys):
    model = _model_with_mesh(tmp_path / "model")
    os.symlink(outside, tmp_path / "model" / "logo.obj")
    joints = paper[0].robot.initial_joint_positions
    config = tmp_path / "robot.yaml"
    config.write_text(
        f"scenario_0: {{robot: {{model_file: {model}, initial_joint_positions: "
        f"{{{', '.join(f'{k}: {v}' for k, v in joints.items())}}}}}}}\n"
    )
    page = tmp_path / "page.html"
    args = ["--config", str(config), "--scenarios", "0", "--duration", "0.05"]
    assert R.main([*args, "--animation", str(page)]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "outside" in captured.err
    assert "recording" not in captured.out and not page.exists()
    assert SECRET not in captured.err + captured.out
    assert R.main([*args, "--animation", str(page), "--allow-mesh-dir", str(outside.parent)]) == 0
    assert SECRET in _embedded(page)  # what the refusal kept out: Meshcat embeds the file


def _embedded(page) -> str:
    """Everything the page's Meshcat commands carry (base64 msgpack in data: URLs), as text."""
    html = page.read_text(encoding="utf-8")
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', html)
    return " ".join(
        repr(msgpack.unpackb(base64.b64decode(b), raw=False, strict_map_key=False)) for b in blobs
    )
