"""The identification of a held payload as a scenario part (``Scenario.identification``), and
its check before anything runs: the parts' pattern (``parts``), in a module of its own.

The estimator reads the measured state after the joint sensor and the base sensor, before the
measurement delay and the compensation: the raw measurement, every noise included. The delay
would only shift the samples (a past state conserves the same zero momentum), and a Kalman
filter's estimate would carry its model's error: before the window ends that model has no
payload, so its estimated rates would bias the parameters. The excitation enters the task's
reference (``builders.trajectory_source``: ``trajectory.ExcitedTrajectorySource``).
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiagramBuilder

from ffsat_drake.builders import (
    joint_excitation,
    joint_noise_bounds,
    model_context,
    payload_frame,
    robot_args,
)
from ffsat_drake.config import IDENTIFIED, ConfigError, Scenario
from ffsat_drake.excitation import planned_states
from ffsat_drake.identification import (
    NUM_PARAMETERS,
    IdentificationError,
    MomentumPayloadEstimator,
    MomentumRegressor,
    check_observable,
    payload_parameters,
)
from ffsat_drake.payload_model import PayloadModelSwitch
from ffsat_drake.plant import make_satellite_plant
from ffsat_drake.tasks import num_outputs

#: The planned states the observability check stacks, evenly over the window.
CHECK_SAMPLES = 200


def add_identification(scenario: Scenario, *, builder: DiagramBuilder, wiring) -> None:
    """The payload's estimator (``identification.MomentumPayloadEstimator``, named
    "payload_estimator") on ``wiring.measured_state`` (a ``parts.ScenarioDiagram``; the chain
    is left as it is), sampling every control period over the window, with its own model of
    the robot without the payload (``model_error`` applied). Logs ``payload_estimate`` (K x 10,
    ``identification.PARAMETER_NAMES``; NaN until every parameter is observable) and
    ``payload_variance`` (K x 10: the covariance's diagonal, of the unprojected estimate), and
    the true ``payload_parameters`` (10). With ``payload.known: identified`` the estimate becomes
    the model of the controller (and of a Kalman filter, ``wiring.payload_model``) half a control
    period after the window's last sample (``payload_model.PayloadModelSwitch``, named
    "payload_model"): the first tick after the window. Nothing without identification."""
    window = scenario.identification.window
    if window is None:
        return
    plant = make_satellite_plant(**robot_args(scenario))
    period = scenario.controller.period
    estimator = builder.AddNamedSystem(
        "payload_estimator",
        MomentumPayloadEstimator(
            plant=plant,
            frame=payload_frame(scenario),
            start=window[0],
            duration=window[1] - window[0],
            period=period,
            lag=instrument_lag(scenario),
            angle_variance=joint_noise_bounds(scenario)[0] ** 2 / 3,  # uniform: δ0² / 3
            model_context=model_context(scenario, plant, with_payload=False),
        ),
    )
    builder.Connect(wiring.measured_state, estimator.get_measured_state_input_port())
    estimate = estimator.get_payload_estimate_output_port()
    p = scenario.payload
    truth = payload_parameters(mass=p.mass, inertia=p.inertia, offset=p.offset)
    wiring.log(
        "payload_estimate",
        estimate,
        lambda samples: {"payload_estimate": samples, "payload_parameters": truth},
    )
    diagonal = np.arange(NUM_PARAMETERS) * (NUM_PARAMETERS + 1)
    wiring.log(
        "payload_covariance",
        estimator.get_payload_covariance_output_port(),
        lambda samples: {"payload_variance": samples[:, diagonal]},
    )
    if p.known != IDENTIFIED:
        return
    switch = builder.AddNamedSystem(
        "payload_model", PayloadModelSwitch(switch_time=window[1] + 0.5 * period)
    )
    builder.Connect(estimate, switch.get_input_port())
    wiring.payload_model = switch.get_output_port()
    builder.Connect(wiring.payload_model, wiring.controller.GetInputPort("payload_model"))


def instrument_lag(scenario: Scenario) -> int:
    """The estimator's instrument lag in control periods: the regressor of one noise draw
    earlier (``noise.period``, which the joint sensor and the base sensor draw at), so that the
    instrument's noise is independent of the sample's."""
    return max(1, int(np.ceil(scenario.noise.period / scenario.controller.period - 1e-9)))


def check_identification(scenario: Scenario, plant: MultibodyPlant, context: Context) -> None:
    """ConfigError (one line) if the identification's excitation cannot identify every
    parameter: it needs one task output per joint (J* square: the joint motion it plans is the
    one the reference makes), and the planned motion (``excitation.planned_states``, the
    joints following the excitation from the initial pose with the base free, in the model
    without the payload) must leave no parameter unobservable
    (``identification.check_observable`` on :data:`CHECK_SAMPLES` states over the window)."""
    window = scenario.identification.window
    if window is None:
        return
    m, n = num_outputs(scenario.tasks()), plant.num_actuators()
    if m != n:
        raise ConfigError(
            f"scenario {scenario.id}: identification: its joint motion reaches the reference "
            f"through a square J*; this robot has {n} joints for {m} task outputs"
        )
    model = model_context(scenario, plant, with_payload=False) or context
    times = np.linspace(window[0], window[1], CHECK_SAMPLES)
    if scenario.identification.excitation > 0:
        motion = joint_excitation(scenario)
    else:  # no excitation: the robot at rest, nothing observable
        motion = lambda t: (np.zeros(n), np.zeros(n), np.zeros(n))  # noqa: E731
    states = planned_states(plant, model, motion, times)
    regressor = MomentumRegressor(plant=plant, frame=payload_frame(scenario), model_context=model)
    try:
        check_observable(regressor.stack(states)[0])
    except IdentificationError as e:
        excitation = scenario.identification.excitation
        raise ConfigError(
            f"scenario {scenario.id}: identification.excitation = {excitation!r}: {e}",
            key="identification.excitation",
            value=excitation,
        ) from None


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = ["CHECK_SAMPLES", "add_identification", "check_identification", "instrument_lag"]
