"""A controller's model of a held payload that changes during the run: the identified
parameters reach the controller (and the Kalman filter) through an input port, so the model
change is part of the Simulator's context, not a side effect.

:class:`PayloadModelSwitch` gives "no payload" until the identification window has ended,
then the estimate (``identification.MomentumPayloadEstimator``'s ``payload_estimate``, constant
after the window: the estimator's discrete state stops changing). :class:`PayloadModelInput`
is the ``payload_model`` input port a system that keeps a model of the robot declares, and
puts that model into its own plant context before it computes. The model after the window is
then a function of the root context (its time and the estimator's state): a run re-started
from a saved context reproduces it, as Drake's systems require.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, LeafSystem, System

from ffsat_drake.identification import NUM_PARAMETERS, spatial_inertia_of
from ffsat_drake.plant import in_body_frame, new_model_context
from ffsat_drake.util import check_number


class PayloadModelSwitch(LeafSystem):
    """The payload a controller's model holds: none before ``switch_time``, the estimate from
    it on.

    .. pydrake_system::

        name: PayloadModelSwitch
        input_ports:
        - payload_estimate
        output_ports:
        - payload_model

    Both are the 10 parameters π (``identification.PARAMETER_NAMES``); ``payload_model`` is NaN
    (no payload) for t < ``switch_time``, and ``payload_estimate`` from then on (read only then).
    """

    def __init__(self, *, switch_time: float):
        LeafSystem.__init__(self)
        self._switch_time = check_number(
            "switch_time", switch_time, minimum=0.0, inclusive=True, unit=" s"
        )
        self._estimate = self.DeclareVectorInputPort("payload_estimate", NUM_PARAMETERS)
        self._model = self.DeclareVectorOutputPort(
            "payload_model",
            NUM_PARAMETERS,
            self._calc,
            prerequisites_of_calc={self.time_ticket(), self._estimate.ticket()},
        )

    @property
    def switch_time(self) -> float:
        return self._switch_time

    def _calc(self, context: Context, output: BasicVector) -> None:
        if context.get_time() < self._switch_time:
            output.SetFromVector(np.full(NUM_PARAMETERS, np.nan))
        else:
            output.SetFromVector(self._estimate.Eval(context))


class PayloadModelInput:
    """The ``payload_model`` input port (π, 10) of ``system``, and how it changes the system's
    model: :meth:`apply` sets the body of ``frame`` in a plant context of the system's model
    to its mass properties in ``model_context`` (None: the plant's) plus the payload π — or
    none when π is not finite or has no positive mass (NaN: "no payload yet"). An unconnected
    port leaves the model as built (``calc_law`` outside a diagram)."""

    def __init__(
        self,
        system: System,
        *,
        plant: MultibodyPlant,
        frame: str,
        model_context: Context | None = None,
    ):
        if not plant.HasFrameNamed(frame):
            raise ValueError(f"frame = {frame!r}: the plant has no such frame")
        self._port = system.DeclareVectorInputPort("payload_model", NUM_PARAMETERS)
        self._plant, self._frame = plant, frame
        self._body = plant.GetFrameByName(frame).body()
        self._M_BBo_B = self._body.CalcSpatialInertiaInBodyFrame(
            new_model_context(plant, model_context)
        )
        self._applied: tuple[Context | None, bytes] = (None, b"")

    @property
    def port(self):
        return self._port

    def apply(self, context: Context, plant_context: Context) -> None:
        """Puts the port's payload (in ``context``) into ``plant_context``'s mass properties; only
        when it differs from the one last put into that same plant context (which is held, so
        that a new context cannot take its place by its id)."""
        if not self._port.HasValue(context):  # not connected: the model as built
            return
        pi = self._port.Eval(context)
        key = pi.tobytes()
        if self._applied[0] is plant_context and self._applied[1] == key:
            return
        M = copy.copy(self._M_BBo_B)
        if math.isfinite(sum(pi.tolist())) and pi[0] > 0:
            M += in_body_frame(self._plant, self._frame, spatial_inertia_of(pi))
        self._body.SetSpatialInertiaInBodyFrame(plant_context, M)
        self._applied = (plant_context, key)


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = ["PayloadModelInput", "PayloadModelSwitch"]
