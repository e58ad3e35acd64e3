"""A 3D animation of one scenario in Meshcat, saved as a standalone HTML page.

:func:`record_animation` builds the scenario's diagram (``simulation.build_diagram``) with a
``MeshcatVisualizer`` on its scene graph, records the simulation, draws the desired circle,
frames the camera on the satellite and the circle, and writes ``Meshcat.StaticHtml()`` to a
file: one self-contained page (three.js and the recording are inlined; it loads nothing from the
network) that replays the run in any browser with WebGL.

:func:`screenshot_html` takes a still of such a page with Debian's headless Chromium (the README
picture and the tests use it).

The Meshcat server listens on localhost only. It runs threads: do not ``fork`` a process that
holds one (the run CLI's pools use ``forkserver``).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
)

from ffsat_drake.scenarios import Scenario

#: Frames per second of the recording (the visualiser's publish period is its inverse).
DEFAULT_FRAME_RATE = 30.0
#: Meshcat paths of what this module adds besides the visualiser's ``/drake/visualizer``.
DESIRED_PATH = "/ffsat/desired_path"
#: Meshcat's default camera (``meshcat/src/index.js``): a perspective camera with a vertical
#: field of view of 75 degrees.
CAMERA_VERTICAL_FOV = math.radians(75.0)
#: The aspect ratio (width / height) the camera framing assumes: narrower windows crop the sides.
CAMERA_ASPECT = 4.0 / 3.0
#: Direction from the view target to the camera (Drake's z-up world): in front (−y) and above.
CAMERA_DIRECTION = (-0.15, -1.0, 0.75)
#: Fraction of the half-width and half-height of the view the framed points may fill.
CAMERA_FILL = 0.8
#: Extra radius [m] around each framed body origin: covers the 0.5 m base cube (half-diagonal
#: 0.43 m) and the base's drift during a run (centimetres).
FRAMING_PADDING = 0.45
#: The Chromium flags of :func:`screenshot_html`: headless, software WebGL (SwiftShader), no
#: first-run, sync, update or background traffic, and every host name unresolvable so that the
#: browser reaches no network at all (a page-initiated request then fails, visibly, in the net
#: log).
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-default-apps",
    "--no-pings",
    "--disable-domain-reliability",
    "--hide-scrollbars",
    "--host-resolver-rules=MAP * ~NOTFOUND",
)


class AnimationPathError(ValueError):
    """The animation's output path is unusable (not ``.html``, a folder, or its folder is missing
    or not writable)."""


class ChromiumNotFoundError(RuntimeError):
    """No ``chromium`` executable on PATH (Debian: ``apt-get install chromium``)."""


def check_html_path(path: str | os.PathLike) -> Path:
    """``path`` as a Path if an HTML file can be written there; AnimationPathError otherwise.

    Allowed: a name ending in ``.html`` or ``.htm`` (an existing file there is replaced) whose
    folder already exists and is writable.
    """
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise AnimationPathError(f"animation file {str(path)!r} must end in .html or .htm")
    if path.is_dir():
        raise AnimationPathError(f"animation file {str(path)!r} is a folder; give a .html name")
    folder = path.parent
    if not folder.is_dir():
        raise AnimationPathError(
            f"animation file {str(path)!r}: the folder {str(folder)!r} does not exist"
        )
    if not os.access(folder, os.W_OK | os.X_OK):
        raise AnimationPathError(
            f"animation file {str(path)!r}: the folder {str(folder)!r} is not writable"
        )
    return path


def start_meshcat(*, port: int | None = None) -> Meshcat:
    """A Meshcat server on localhost (``port`` None: the first free one from 7000); print its
    ``web_url()`` and open it in a browser to watch live."""
    return Meshcat(MeshcatParams(host="localhost", port=port))


def framing_points(scenario: Scenario) -> np.ndarray:
    """Points (N, 3) [m] the view must hold: one lap of the desired circle, and the base, joint
    and end-effector origins at the scenario's initial pose."""
    from ffsat_drake.plant import (
        BASE_BODY,
        JOINT_NAMES,
        end_effector_frame,
        make_satellite_plant,
        set_default_joint_angles,
    )

    plant = make_satellite_plant(model_file=scenario.model_file or None)
    set_default_joint_angles(plant, scenario.initial_joint_positions)
    context = plant.CreateDefaultContext()
    frames = [plant.GetBodyByName(BASE_BODY).body_frame()]
    frames += [plant.GetJointByName(name).frame_on_child() for name in JOINT_NAMES]
    frames.append(end_effector_frame(plant))
    bodies = np.array([f.CalcPoseInWorld(context).translation() for f in frames])
    return np.vstack([bodies, desired_path_points(scenario).T])


def camera_pose(
    points: np.ndarray, *, padding: float = FRAMING_PADDING
) -> tuple[np.ndarray, np.ndarray]:
    """(p_WC, p_WT): a camera position and view target that hold every point (N, 3), grown by
    ``padding`` [m], within the view of Meshcat's default camera (vertical field of view 75°,
    aspect ``CAMERA_ASPECT``), looking along ``-CAMERA_DIRECTION``."""
    points = np.asarray(points, dtype=float)
    p_WT = 0.5 * (points.min(axis=0) + points.max(axis=0))
    back = np.asarray(CAMERA_DIRECTION, dtype=float)
    back /= np.linalg.norm(back)
    forward = -back
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_v = CAMERA_FILL * math.tan(CAMERA_VERTICAL_FOV / 2)
    tan_h = CAMERA_ASPECT * tan_v
    distance = 0.0
    for p in points - p_WT:
        depth = p @ forward  # along the view direction, from the target
        # The point is in view when |p·right| + padding <= (distance + depth - padding) tan_h.
        for offset, tan in ((abs(p @ right), tan_h), (abs(p @ up), tan_v)):
            distance = max(distance, (offset + padding) / tan - depth + padding)
    return p_WT + distance * back, p_WT


def desired_path_points(scenario: Scenario, *, num_points: int = 361) -> np.ndarray:
    """One lap of the desired circle (3, num_points) [m], closed (first point = last point)."""
    from ffsat_drake.simulation import trajectory_source

    return trajectory_source(scenario).lap_positions(num_points).T


def draw_scene_extras(meshcat: Meshcat, scenario: Scenario) -> None:
    """The desired path as a red line, and the camera framed on the satellite and the path."""
    meshcat.SetLine(
        DESIRED_PATH, desired_path_points(scenario), line_width=3.0, rgba=Rgba(0.85, 0.1, 0.1, 1)
    )
    p_WC, p_WT = camera_pose(framing_points(scenario))
    meshcat.SetCameraPose(p_WC, p_WT)


def record_animation(
    scenario: Scenario,
    path: str | os.PathLike,
    *,
    meshcat: Meshcat | None = None,
    frame_rate: float = DEFAULT_FRAME_RATE,
) -> Path:
    """Simulates ``scenario`` (seeded as ``simulation.simulate`` does) with a Meshcat
    visualiser, and writes the recording as a standalone HTML page at ``path`` (atomically: a
    temporary file in the same folder, then a rename); returns the path.

    The page opens on the satellite and the desired circle (red) and plays the run once in real
    time (Meshcat's Animation controls change the speed and scrub). Pass ``meshcat`` to watch
    live in a browser at ``meshcat.web_url()`` (the scene is replaced); by default a temporary
    server on localhost is used.

    Raises AnimationPathError for an unusable path (before simulating), SingularityError if the
    arm reaches a dynamic singularity (nothing is written then).
    """
    from ffsat_drake.simulation import build_diagram, make_simulator

    path = check_html_path(path)
    if not (math.isfinite(frame_rate) and frame_rate > 0):
        raise ValueError(f"frame_rate = {frame_rate!r}; must be a finite number > 0 [1/s]")
    meshcat = meshcat or start_meshcat()
    meshcat.Delete(DESIRED_PATH)  # the visualiser replaces its own /drake/visualizer
    meshcat.DeleteRecording()
    params = MeshcatVisualizerParams(publish_period=1 / frame_rate)
    added = {}

    def add_visualizer(builder, built):
        added["visualizer"] = MeshcatVisualizer.AddToBuilder(
            builder, built.scene_graph, meshcat, params
        )

    built = build_diagram(scenario, add_extras=add_visualizer)
    visualizer = added["visualizer"]
    draw_scene_extras(meshcat, scenario)
    simulator = make_simulator(built, scenario)
    visualizer.StartRecording(set_transforms_while_recording=True)
    simulator.Initialize()
    simulator.AdvanceTo(scenario.duration)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    _write_text_atomically(path, meshcat.StaticHtml())
    return path


def _write_text_atomically(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def find_chromium() -> str | None:
    """The path of a Chromium executable on PATH (``chromium``, ``chromium-browser``), or None."""
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot_html(
    html: str | os.PathLike,
    png: str | os.PathLike,
    *,
    window_size: tuple[int, int] = (1024, 768),
    virtual_time_budget_ms: int = 5000,
    net_log: str | os.PathLike | None = None,
    timeout: float = 60.0,
    attempts: int = 2,
) -> Path:
    """A PNG screenshot of the local page ``html`` by headless Chromium (``CHROMIUM_FLAGS``: a
    fresh profile, software WebGL, no network), after ``virtual_time_budget_ms`` of page time.
    ``net_log``: also write Chromium's network log (JSON) there. Returns ``png``.

    Headless Chromium now and then never returns from a virtual-time screenshot: an attempt that
    takes longer than ``timeout`` seconds is killed (its whole process group) and retried, up to
    ``attempts`` times in all.

    Raises ChromiumNotFoundError, or RuntimeError if Chromium fails or writes no picture.
    """
    chromium = find_chromium()
    if chromium is None:
        raise ChromiumNotFoundError("no chromium on PATH (Debian: apt-get install chromium)")
    html, png = Path(html).resolve(), Path(png).resolve()
    failures = []
    for _ in range(max(1, attempts)):
        png.unlink(missing_ok=True)
        with tempfile.TemporaryDirectory(prefix="ffsat_chromium_") as profile:
            command = [
                chromium,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={profile}",
                f"--window-size={window_size[0]},{window_size[1]}",
                f"--virtual-time-budget={int(virtual_time_budget_ms)}",
                f"--screenshot={png}",
            ]
            if net_log is not None:
                command.append(f"--log-net-log={Path(net_log).resolve()}")
            command.append(html.as_uri())
            failure = _run_chromium(command, timeout)
        if failure is None and png.is_file():
            return png
        failures.append(failure or "it wrote no screenshot")
    raise RuntimeError(f"chromium failed {len(failures)} time(s): " + "; ".join(failures))


def _run_chromium(command: list[str], timeout: float) -> str | None:
    """Runs Chromium in a new process group; None if it exited by itself, else why not (after
    killing the group: the browser's renderer and GPU processes too)."""
    process = subprocess.Popen(
        command,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        _, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        return f"no answer within {timeout:g} s"
    with contextlib.suppress(ProcessLookupError):  # helpers left behind by the browser
        os.killpg(process.pid, signal.SIGKILL)
    if process.returncode != 0:
        tail = " | ".join(stderr.strip().splitlines()[-3:])
        return f"exit code {process.returncode}: {tail}"
    return None
