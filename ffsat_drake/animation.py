"""A 3D animation of one scenario in Meshcat, saved as a standalone HTML page.

:func:`record_animation` builds the scenario's diagram (``simulation.build_diagram``) with a
``MeshcatVisualizer`` on its scene graph, records the simulation, draws the desired circle,
frames the camera on the satellite and the circle, and writes ``Meshcat.StaticHtml()`` to a
file: one self-contained page (three.js and the recording are inlined; it loads nothing from the
network) that replays the run in any browser with WebGL.

Stills of such a page by headless Chromium (the README picture, the tests) are taken by
``ffsat_drake.extras.browser``, outside the library.

The Meshcat server listens on localhost only. It runs threads: do not ``fork`` a process that
holds one (the run CLI's pools use ``forkserver``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import unquote

import numpy as np
from pydrake.geometry import (
    Convex,
    GeometryId,
    GeometryInstance,
    MakePhongIllustrationProperties,
    Mesh,
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from ffsat_drake.config import Scenario
from ffsat_drake.plant import ModelError
from ffsat_drake.util import write_atomically

#: Frames per second of the recording (the visualiser's publish period is its inverse).
DEFAULT_FRAME_RATE = 30.0
#: Meshcat paths of what this module adds besides the visualiser's ``/drake/visualizer``.
DESIRED_PATH = "/ffsat/desired_path"
#: The payload's colour: green if the controller's model has it (``known``), orange if not, blue
#: if it is identified during the run.
PAYLOAD_COLOR = {True: Rgba(0.2, 0.7, 0.3, 1.0), False: Rgba(0.95, 0.55, 0.1, 1.0),
                 "identified": Rgba(0.2, 0.45, 0.85, 1.0)}  # fmt: skip
#: The smallest payload sphere drawn [m] (a point mass has no size of its own).
PAYLOAD_MIN_RADIUS = 0.03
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


class AnimationPathError(ValueError):
    """The animation's output path is unusable (not ``.html``, a folder, or its folder is missing
    or not writable)."""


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


class MeshOutsideModelError(ModelError):
    """A mesh the model names (or a file a mesh names: an OBJ's materials and their textures,
    a glTF's buffers and images) lies outside the folders a page may embed from."""


def mesh_folders(scenario: Scenario, allowed: Sequence[str | os.PathLike] = ()) -> list[Path]:
    """The folders whose files the page may embed, symlinks resolved: the model file's own
    folder (its ``package.xml`` package, if it has one, is that folder), the ``ffsat_drake``
    package it resolves ``package://ffsat_drake/`` through, and ``allowed``."""
    from ffsat_drake.plant import default_model_file, models_dir

    model = Path(scenario.robot.model_file or default_model_file())
    return [Path(folder).resolve() for folder in (model.parent, models_dir(), *allowed)]


def check_meshes(scenario: Scenario, allowed: Sequence[str | os.PathLike] = ()) -> list[Path]:
    """The files the page of ``scenario`` would embed (every Mesh and Convex shape of the
    model's scene graph, the files they name), symlinks resolved; MeshOutsideModelError if one
    lies outside :func:`mesh_folders`: Meshcat would put any file a model names — a symlink
    to ``/etc/shadow`` included — in the page. Loads the model, simulates nothing."""
    from ffsat_drake.builders import robot_args
    from ffsat_drake.plant import add_satellite

    _, scene_graph = add_satellite(DiagramBuilder(), **robot_args(scenario))
    inspector = scene_graph.model_inspector()
    meshes = []
    for geometry in inspector.GetAllGeometryIds():
        shape = inspector.GetShape(geometry)
        if isinstance(shape, (Mesh, Convex)) and shape.source().is_path():
            meshes.append(Path(shape.source().path()))
    folders = mesh_folders(scenario, allowed)
    files = []
    for mesh in meshes:
        for name in (mesh, *_named_files(mesh)):
            path = name.resolve()
            if not any(path.is_relative_to(folder) for folder in folders):
                raise MeshOutsideModelError(
                    f"the model names the mesh file {str(name)!r}, which is {str(path)!r}: "
                    f"outside {', '.join(repr(str(f)) for f in folders)}; the page embeds "
                    "only files under the model's folder or its package (--allow-mesh-dir DIR "
                    "allows one more)"
                )
            files.append(path)
    return files


def _named_files(mesh: Path) -> list[Path]:
    """The files a mesh file names, which Meshcat embeds with it: an OBJ's material libraries
    (``mtllib``) and their texture maps (``map_*``), a glTF's buffers and images (``uri``, not
    ``data:``). Unreadable or malformed: none (Drake reports the mesh itself)."""
    try:
        if mesh.suffix.lower() == ".obj":
            libraries = [
                mesh.parent / line.split(None, 1)[1].strip()
                for line in mesh.read_text(errors="replace").splitlines()
                if line.startswith("mtllib ")
            ]
            textures = [
                library.parent / line.split()[-1]
                for library in libraries
                if library.is_file()
                for line in library.read_text(errors="replace").splitlines()
                if line.lstrip().startswith("map_") and len(line.split()) > 1
            ]
            return libraries + textures
        if mesh.suffix.lower() == ".gltf":
            document = json.loads(mesh.read_text())
            entries = [*document.get("buffers", []), *document.get("images", [])]
            return [
                mesh.parent / unquote(e["uri"])
                for e in entries
                if isinstance(e.get("uri"), str) and not e["uri"].startswith("data:")
            ]
    except (OSError, ValueError, AttributeError, TypeError):
        pass
    return []


def start_meshcat(*, port: int | None = None) -> Meshcat:
    """A Meshcat server on localhost (``port`` None: the first free one from 7000); print its
    ``web_url()`` and open it in a browser to watch live."""
    return Meshcat(MeshcatParams(host="localhost", port=port))


def framing_points(scenario: Scenario) -> np.ndarray:
    """Points (N, 3) [m] the view must hold: one lap of every desired path, and the origins of
    every body and end-effector frame at the scenario's initial pose."""
    from ffsat_drake.builders import make_robot_plant
    from ffsat_drake.plant import robot_bodies

    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    frames = [body.body_frame() for body in robot_bodies(plant)]
    frames += [plant.GetFrameByName(e.frame) for e in scenario.robot.end_effectors]
    bodies = np.array([f.CalcPoseInWorld(context).translation() for f in frames])
    return np.vstack([bodies, *(path.T for path in desired_paths(scenario))])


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


def desired_paths(scenario: Scenario, *, num_points: int = 361) -> list[np.ndarray]:
    """One lap of each end effector's desired circle, (3, num_points) [m] each, closed (first
    point = last point)."""
    from ffsat_drake.builders import circle_source

    return [
        circle_source(e.trajectory).lap_positions(num_points).T
        for e in scenario.robot.end_effectors
    ]


def payload_radius(mass: float, inertia) -> float:
    """The radius [m] of a uniform solid sphere with the payload's ``mass`` and the mean of its
    principal moments ``inertia`` (I = 2/5 m r²), at least :data:`PAYLOAD_MIN_RADIUS`."""
    return max(PAYLOAD_MIN_RADIUS, math.sqrt(2.5 * float(np.mean(inertia)) / mass))


def add_payload_geometry(
    plant: MultibodyPlant, scene_graph: SceneGraph, scenario: Scenario
) -> GeometryId | None:
    """The scenario's payload (mass > 0) as an illustration sphere (:func:`payload_radius`,
    :data:`PAYLOAD_COLOR`) centred on its centre of mass, on the body B that holds it: X_BP =
    X_BF · [I, offset], F the payload's frame. Registered directly in SceneGraph on the plant's
    frame of B, so it moves with B and changes nothing the plant computes. None without a
    payload."""
    from ffsat_drake.builders import payload_frame

    payload = scenario.payload
    if not payload.mass:
        return None
    frame_F = plant.GetFrameByName(payload_frame(scenario))
    X_BP = frame_F.GetFixedPoseInBodyFrame() @ RigidTransform(np.asarray(payload.offset, float))
    instance = GeometryInstance(X_BP, Sphere(payload_radius(payload.mass, payload.inertia)),
                                "payload")  # fmt: skip
    instance.set_illustration_properties(
        MakePhongIllustrationProperties(PAYLOAD_COLOR[payload.known].rgba)
    )
    frame_id = plant.GetBodyFrameIdOrThrow(frame_F.body().index())
    return scene_graph.RegisterGeometry(plant.get_source_id(), frame_id, instance)


def draw_scene_extras(meshcat: Meshcat, scenario: Scenario) -> None:
    """Every desired path as a red line, and the camera framed on the robot and the paths."""
    for i, points in enumerate(desired_paths(scenario)):
        path = DESIRED_PATH if i == 0 else f"{DESIRED_PATH}_{i}"
        meshcat.SetLine(path, points, line_width=3.0, rgba=Rgba(0.85, 0.1, 0.1, 1))
    p_WC, p_WT = camera_pose(framing_points(scenario))
    meshcat.SetCameraPose(p_WC, p_WT)


def record_animation(
    scenario: Scenario,
    path: str | os.PathLike,
    *,
    meshcat: Meshcat | None = None,
    frame_rate: float = DEFAULT_FRAME_RATE,
    allowed_mesh_dirs: Sequence[str | os.PathLike] = (),
) -> Path:
    """Simulates ``scenario`` (seeded as ``simulation.simulate`` does) with a Meshcat
    visualiser, and writes the recording as a standalone HTML page at ``path`` (atomically: a
    temporary file in the same folder, then a rename); returns the path.

    The page opens on the satellite, its payload if it holds one (a sphere: green if the
    controller knows it, orange if not) and the desired circle (red) and plays the run once in real
    time (Meshcat's Animation controls change the speed and scrub). Pass ``meshcat`` to watch
    live in a browser at ``meshcat.web_url()`` (the scene is replaced); by default a temporary
    server on localhost is used.

    The page embeds the model's mesh files: only those under the model's folder, its
    package or ``allowed_mesh_dirs`` (:func:`check_meshes`).

    Raises AnimationPathError for an unusable path and MeshOutsideModelError for a mesh
    elsewhere (both before simulating), SingularityError if the arm reaches a dynamic
    singularity (nothing is written then).
    """
    from ffsat_drake.simulation import build_diagram, make_simulator, run_to_end

    path = check_html_path(path)
    if not (math.isfinite(frame_rate) and frame_rate > 0):
        raise ValueError(f"frame_rate = {frame_rate!r}; must be a finite number > 0 [1/s]")
    check_meshes(scenario, allowed_mesh_dirs)
    meshcat = meshcat or start_meshcat()
    meshcat.Delete(DESIRED_PATH.rsplit("/", 1)[0])  # our paths; the visualiser replaces its own
    meshcat.DeleteRecording()
    params = MeshcatVisualizerParams(publish_period=1 / frame_rate)
    added = {}

    def add_visualizer(builder, built):
        add_payload_geometry(built.plant, built.scene_graph, scenario)
        added["visualizer"] = MeshcatVisualizer.AddToBuilder(
            builder, built.scene_graph, meshcat, params
        )

    built = build_diagram(scenario, add_extras=add_visualizer)
    visualizer = added["visualizer"]
    draw_scene_extras(meshcat, scenario)
    simulator = make_simulator(built, scenario)
    visualizer.StartRecording(set_transforms_while_recording=True)
    run_to_end(simulator, built.monitors, duration=scenario.duration)  # a target's grasp too
    visualizer.StopRecording()
    visualizer.PublishRecording()
    write_atomically(path, lambda f: f.write(meshcat.StaticHtml()), mode="w")
    return path
