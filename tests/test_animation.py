"""The 3D animation (ffsat_drake.animation, the run CLI's --animation): the standalone HTML page
holds the whole recording, loads nothing from the network, and actually draws the satellite in a
browser (headless Chromium with software WebGL, driven by ffsat_drake.extras.browser)."""

import base64
import dataclasses
import json
import os
import re

import msgpack
import numpy as np
import pytest
from PIL import Image

from ffsat_drake import animation, cli
from ffsat_drake import run as R
from ffsat_drake.config import load_scenarios
from ffsat_drake.extras import browser

DURATION = 2.0  # simulated seconds of the recorded run
WINDOW = (1024, 768)  # screenshot size [px]
BODIES = ("base", "link1", "link2", "link3")


def _commands(html: str) -> list[dict]:
    """The Meshcat commands embedded in a StaticHtml page (base64 msgpack in data: URLs)."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', html)
    return [msgpack.unpackb(base64.b64decode(b), raw=False, strict_map_key=False) for b in blobs]


@pytest.fixture(scope="module")
def scenario():
    return dataclasses.replace(load_scenarios()[0], duration=DURATION)


@pytest.fixture(scope="module")
def page(scenario, tmp_path_factory):
    path = tmp_path_factory.mktemp("animation") / "scenario_0.html"
    assert animation.record_animation(scenario, path) == path
    return path


def test_page_loads_nothing_from_the_network(page):
    html = page.read_text(encoding="utf-8")
    # No external script, stylesheet, image or module: every src/href is inline or absent ...
    for tag in re.findall(r"<(?:script|link|img|iframe)\b[^>]*>", html, flags=re.I):
        assert not re.search(r"\b(?:src|href)\s*=", tag, flags=re.I), tag
    assert not re.search(r"""\bimport\s*(?:[\w{}*,\s]+from\s*)?["']https?:""", html)
    # ... and every fetch() of the page reads a data: URL (the embedded scene and recording).
    fetched = re.findall(r"""\bfetch\(\s*["'`]([^"'`]{0,40})""", html)
    assert fetched and all(url.startswith("data:") for url in fetched), set(fetched)


def test_page_holds_the_whole_recording(page, scenario):
    commands = _commands(page.read_text(encoding="utf-8"))
    [recording] = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"].rsplit("/", 1)[-1]: a["clip"] for a in recording["animations"]}
    assert set(BODIES) <= set(clips), sorted(clips)
    fps = animation.DEFAULT_FRAME_RATE
    for body in BODIES:
        clip = clips[body]
        assert clip["fps"] == fps
        tracks = {t["name"]: t for t in clip["tracks"]}
        assert set(tracks) == {".position", ".quaternion"}
        times = [k["time"] for k in tracks[".position"]["keys"]]  # frame numbers
        # Frames span the run, from t = 0 to its end, one per 1/fps s.
        assert times[0] == 0 and times[-1] == round(scenario.duration * fps)
        assert len(times) >= 0.9 * scenario.duration * fps
    # The arm moves: the tip link's pose changes over the recording.
    keys = {t["name"]: t["keys"] for t in clips["link3"]["tracks"]}
    positions = np.array([k["value"] for k in keys[".position"]])
    assert np.ptp(positions, axis=0).max() > 1e-3
    # The desired path and the camera framing are in the page too.
    paths = {c.get("path") for c in commands}
    assert animation.DESIRED_PATH in paths
    assert "/Cameras/default/rotated/<object>" in paths
    assert any(c["type"] == "set_target" for c in commands)
    assert recording["options"]["play"] is True


def test_bad_paths_are_refused(tmp_path):
    for bad, why in (
        (tmp_path / "x.txt", "must end in .html"),
        (tmp_path / "missing" / "x.html", "does not exist"),
    ):
        with pytest.raises(animation.AnimationPathError, match=why):
            animation.check_html_path(bad)
    (tmp_path / "folder.html").mkdir()
    with pytest.raises(animation.AnimationPathError, match="is a folder"):
        animation.check_html_path(tmp_path / "folder.html")


def test_cli_animation(tmp_path, capsys):
    page = tmp_path / "cli.html"
    args = ["--scenarios", "7", "0", "--duration", "0.5", "--animation", page, "--out", tmp_path]
    assert R.main([str(a) for a in args]) == cli.EXIT_OK
    out, _ = capsys.readouterr()
    assert "recording scenario 7" in out and page.is_file()
    assert not list(tmp_path.glob("scenario_*.npz"))  # instead of the normal run
    [recording] = [c for c in _commands(page.read_text()) if c["type"] == "set_animation"]
    assert recording["animations"]
    for bad in (tmp_path / "missing" / "a.html", tmp_path / "a.png"):
        code = R.main(["--scenarios", "0", "--animation", str(bad)])
        _, err = capsys.readouterr()
        assert code == cli.EXIT_USAGE
        assert err.count("\n") == 1 and "animation file" in err, err


# ---------------------------------------------------------------------------------------------
# In a browser.


def _chromium_or_skip():
    """Absent chromium fails the test in CI (the CI variable set: .ci/run installs chromium) and
    skips it elsewhere."""
    if browser.find_chromium() is None:
        if "CI" in os.environ:
            pytest.fail("CI is set but chromium is not on PATH (.ci/run installs it)")
        pytest.skip("chromium is not on PATH and CI is not set (Debian: apt-get install chromium)")


def _page_requests(net_log) -> list[str]:
    """URLs the page itself asked for (Chromium's own background requests have the initiator
    'not an origin'; a file:// page's requests have 'null')."""
    log = json.loads(net_log.read_text())
    start_job = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    return [
        e["params"]["url"]
        for e in log["events"]
        if e["type"] == start_job
        and "url" in e.get("params", {})
        and e["params"].get("initiator") != "not an origin"
    ]


def _project(points, p_WC, p_WT, size):
    """Pixel coordinates (N, 2) of world points seen by Meshcat's camera (vertical field of view
    75°, z up) at p_WC looking at p_WT, in a window of ``size``."""
    forward = (p_WT - p_WC) / np.linalg.norm(p_WT - p_WC)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = np.asarray(points) - p_WC
    depth = d @ forward
    tan = np.tan(animation.CAMERA_VERTICAL_FOV / 2)
    x = (d @ right) / (depth * tan * size[0] / size[1])
    y = (d @ up) / (depth * tan)
    return np.column_stack([(x + 1) / 2 * size[0], (1 - y) / 2 * size[1]])


@pytest.mark.slow
def test_chromium_draws_the_satellite(page, scenario, tmp_path):
    """Screenshots of the page (its recording paused at the end of the run) and of an empty
    Meshcat scene with the same camera: they differ where the satellite stands, and the page
    requested nothing from the network.

    An empty scene is not blank (sky gradient, grid, axes triad), so the test compares the two
    screenshots pixel by pixel: a pixel "changed" if one of its channels moved by more than 40
    of 255. Two screenshots of the same page are identical here (SwiftShader renders
    deterministically; measured: 0 of 786 432 pixels differ), so any change is the model; the
    base's lit faces move their pixels by ~70-90 against the grey floor, its shaded face by less.
    In the box around the projected base cube (0.5 m, ~150 px here) 57 % of the pixels changed
    (measured): the cube fills about 2/3 of its box, minus the dark face. Requiring 30 % leaves
    room for lighting and the base's drift of a few centimetres, while an undrawn model gives
    0 %; the arm and the red circle must change at least 1000 more pixels (measured: 3600).
    """
    _chromium_or_skip()
    p_WC, p_WT = animation.camera_pose(animation.framing_points(scenario))
    meshcat = animation.start_meshcat()
    meshcat.SetCameraPose(p_WC, p_WT)
    empty = tmp_path / "empty.html"
    empty.write_text(meshcat.StaticHtml(), encoding="utf-8")

    net_log = tmp_path / "net.json"
    shot = browser.screenshot_html(
        page, tmp_path / "page.png", window_size=WINDOW, net_log=net_log, recording_time=DURATION
    )
    blank = browser.screenshot_html(empty, tmp_path / "empty.png", window_size=WINDOW)
    assert _page_requests(net_log) == []

    a = np.asarray(Image.open(shot).convert("RGB"), dtype=int)
    b = np.asarray(Image.open(blank).convert("RGB"), dtype=int)
    assert a.shape == b.shape == (WINDOW[1], WINDOW[0], 3)
    changed = np.abs(a - b).max(axis=2) > 40

    # The base cube (0.5 m, at the origin at t = 0; it drifts by centimetres).
    corners = 0.25 * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    pixels = _project(corners, p_WC, p_WT, WINDOW)
    (x0, y0), (x1, y1) = pixels.min(axis=0), pixels.max(axis=0)
    box = changed[int(y0) : int(y1) + 1, int(x0) : int(x1) + 1]
    assert box.size > 2000, (x0, y0, x1, y1)  # the cube is well in view, not a few pixels
    assert box.mean() > 0.3, f"only {box.mean():.1%} of the base's pixels differ from empty"
    # The arm and the red circle change pixels in the rest of the view too.
    outside = changed.sum() - box.sum()
    assert outside > 1000, outside


def test_network_check_sees_a_remote_script(tmp_path):
    """The net-log check of the test above is not vacuous: a page that loads a script from a
    (unresolvable) remote host shows up in it."""
    _chromium_or_skip()
    bad = tmp_path / "remote.html"
    bad.write_text('<script src="https://cdn.example.invalid/three.js"></script>remote')
    net_log = tmp_path / "net.json"
    browser.screenshot_html(bad, tmp_path / "remote.png", window_size=(200, 100), net_log=net_log)
    assert _page_requests(net_log) == ["https://cdn.example.invalid/three.js"]


@pytest.mark.slow
def test_a_page_that_never_loads_fails_clearly(tmp_path):
    """A page whose script never returns: screenshot_html gives up at its budget with an error
    that names the step, instead of hanging."""
    _chromium_or_skip()
    stuck = tmp_path / "stuck.html"
    stuck.write_text("<script>while (true) {}</script>stuck")
    with pytest.raises(browser.ChromiumError, match=r"chromium, \w[^:]*: .*within the 8 s budget"):
        browser.screenshot_html(stuck, tmp_path / "stuck.png", timeout=8)
    assert not (tmp_path / "stuck.png").exists()


def test_the_payload_is_drawn_where_it_is_held(tmp_path):
    """A payload is a sphere on the body that holds it: in the page, link3's first recorded
    pose composed with the sphere's pose in link3 puts the sphere's centre where the plant's
    kinematics put the payload's centre of mass (the end-effector frame plus the offset, at the
    initial state), its radius is that of a uniform sphere of its mass and inertia
    (I = 2/5 m r²: 0.05 = 0.4 · 5 · r², r = 0.158 m) and its colour says "unknown"."""
    from ffsat_drake.builders import make_robot_plant
    from ffsat_drake.config import Payload

    payload = Payload(mass=5.0, inertia=[0.05] * 3, offset=[0.1, 0.05, -0.02], known=False)
    scenario = dataclasses.replace(load_scenarios()[0], duration=0.1, payload=payload)
    path = animation.record_animation(scenario, tmp_path / "payload.html")
    commands = _commands(path.read_text(encoding="utf-8"))
    [sphere] = [c for c in commands if c["type"] == "set_object" and c["path"].endswith("/payload")]
    assert sphere["path"].rsplit("/", 2)[1] == "link3"
    [geometry] = sphere["object"]["geometries"]
    assert geometry["type"] == "SphereGeometry"
    assert geometry["radius"] == pytest.approx(np.sqrt(0.05 / (0.4 * 5.0)), rel=1e-12)
    color = sphere["object"]["materials"][0]["color"]  # 0xRRGGBB
    rgb = np.array([color >> 16, (color >> 8) & 255, color & 255])
    assert np.abs(rgb - 255 * np.array([0.95, 0.55, 0.1])).max() <= 1  # orange: unknown
    [pose] = [c for c in commands if c["type"] == "set_transform" and c["path"] == sphere["path"]]
    X_BP = np.array(pose["matrix"]).reshape(4, 4).T  # three.js: column-major
    [recording] = [c for c in commands if c["type"] == "set_animation"]
    [clip] = [a["clip"] for a in recording["animations"] if a["path"].endswith("/link3")]
    first = {t["name"]: t["keys"][0]["value"] for t in clip["tracks"]}
    x, y, z, w = first[".quaternion"]
    R_WB = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip
    p_WP = np.array(first[".position"]) + R_WB @ X_BP[:3, 3]
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    frame_E = plant.GetFrameByName("end_effector")
    expected = plant.CalcPointsPositions(context, frame_E, payload.offset, plant.world_frame())
    np.testing.assert_allclose(p_WP, expected[:, 0], atol=1e-6)  # the page's float32 poses


def test_no_payload_no_sphere(page):
    commands = _commands(page.read_text(encoding="utf-8"))
    assert not [c for c in commands if str(c.get("path", "")).endswith("/payload")]


def test_a_capture_is_recorded_with_its_grasp(tmp_path):
    """A target scenario's page records the object too, and the run as ``simulate`` runs it:
    the parts' monitors included, so the weld switches on and ``capture.end: grasp`` ends the
    recording one log period after the hold, as it ends the simulated run (without the
    monitors the recording would run its full 3 s, the object never held)."""
    from pathlib import Path

    from ffsat_drake.simulation import simulate

    study = Path(__file__).parents[1] / "studies" / "capture" / "scenarios.yaml"
    scenario = load_scenarios(study)[100]  # the box at rest, 5 cm away, no noise
    end = simulate(scenario)["t"][-1]
    assert end < 0.5 * scenario.duration
    path = animation.record_animation(scenario, tmp_path / "capture.html")
    [recording] = [c for c in _commands(path.read_text()) if c["type"] == "set_animation"]
    clips = {a["path"].rsplit("/", 1)[-1]: a["clip"] for a in recording["animations"]}
    assert "target" in clips, sorted(clips)
    fps = animation.DEFAULT_FRAME_RATE
    times = [k["time"] for k in clips["link3"]["tracks"][0]["keys"]]
    assert abs(times[-1] - end * fps) <= 1  # frame numbers: the run's end, to a frame
