"""The parts of a target scenario after the grasp (issue #31, points 4 and 5): the hold law and
the controller's model of the held object (``detumble``). ``capture_parts.for_target`` puts
them among a target scenario's parts:

- :func:`add_detumble_law` (after ``parts.add_controller``): ``detumble.DetumbleLaw``
  ("detumble_law") between the approach law and the actuation chain, with its own model of the
  robot (``builders.model_context``: model errors and a known payload); ``u_cmd`` is its
  output, the approach law's torque until the grasp.
- :func:`add_held_object` (after ``capture_parts.add_grasp``): ``detumble.HeldObjectModel``
  ("held_object_model") on the capture's phase, the object's mass properties
  (``capture.inertia_error`` applied) into the approach law's and the hold law's
  ``payload_model`` ports from the grasp on; the hold law's inputs; the phase's last change,
  detumble -> hold (``detumble.RestMonitor``, after the weld's switch). Logs ``held_object``
  (K x 10: the model's π, NaN before the grasp) and ``detumble_threshold`` (deg/s).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from ffsat_drake.builders import model_context, robot_args
from ffsat_drake.config import Scenario
from ffsat_drake.detumble import DetumbleLaw, HeldObjectModel, RestMonitor, held_object_parameters
from ffsat_drake.parts import _as
from ffsat_drake.plant import make_satellite_plant


def add_detumble_law(scenario: Scenario, *, builder: DiagramBuilder, wiring) -> None:
    """The hold law after the approach law on the actuation chain (the module's docstring)."""
    plant = make_satellite_plant(**robot_args(scenario))
    law = builder.AddNamedSystem(
        "detumble_law",
        DetumbleLaw(
            plant=plant,
            frame=scenario.robot.end_effectors[0].frame,
            bandwidth=scenario.capture.hold_bandwidth,
            period=scenario.controller.period,
            plant_context=model_context(scenario, plant),
        ),
    )
    builder.Connect(wiring.actuation, law.GetInputPort("approach_actuation"))
    wiring.actuation = law.GetOutputPort("actuation")
    wiring.log("u_cmd", wiring.actuation, _as("u_cmd"))


def add_held_object(scenario: Scenario, *, builder: DiagramBuilder, wiring) -> None:
    """The held object's model from the grasp on, the hold law's inputs and the rest monitor
    (the module's docstring)."""
    built, capture = wiring.capture, scenario.capture
    grapple = built.grasp.grapple
    parameters = held_object_parameters(
        built.target_body.default_spatial_inertia(),
        grapple.GetFixedPoseInBodyFrame(),
        inertia_error=capture.inertia_error,
    )
    phase = builder.GetSubsystemByName("capture_phase")
    law = builder.GetSubsystemByName("detumble_law")
    model = builder.AddNamedSystem("held_object_model", HeldObjectModel(parameters=parameters))
    builder.Connect(phase.GetOutputPort("phase"), model.GetInputPort("phase"))
    wiring.payload_model = model.GetOutputPort("payload_model")
    for system in (wiring.controller, law):  # a baseline approach law has no such port
        if system.HasInputPort("payload_model"):
            builder.Connect(wiring.payload_model, system.GetInputPort("payload_model"))
    builder.Connect(phase.GetOutputPort("phase"), law.GetInputPort("phase"))
    builder.Connect(wiring.measured_state, law.GetInputPort("estimated_state"))
    rate = np.radians(capture.detumble_threshold)
    dwell = 1.0 / capture.hold_bandwidth  # RestMonitor: a rate through zero is not rest
    wiring.monitors.append(RestMonitor(plant=wiring.plant, phase=phase, rate=rate, dwell=dwell))
    threshold = np.array(capture.detumble_threshold)
    wiring.log(
        "held_object_model",
        wiring.payload_model,
        lambda samples: {"held_object": samples, "detumble_threshold": threshold},
    )


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = ["add_detumble_law", "add_held_object"]
