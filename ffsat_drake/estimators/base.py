"""What every estimator shares: the ``measured_state`` input and ``estimated_state`` output, both
sized as the plant's state, and a sample period."""

from __future__ import annotations

from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import LeafSystem

from ffsat_drake.plant import check_plant
from ffsat_drake.util import check_number


class Estimator(LeafSystem):
    """The ports and period of an estimator (a subclass declares its state, events and
    :meth:`_declare_estimated_state` with its calculation)."""

    def __init__(self, *, plant: MultibodyPlant, period: float):
        super().__init__()
        check_plant(plant)
        self._period = check_number("period", period, minimum=0.0, inclusive=False, unit=" s")
        self._nx = plant.num_multibody_states()
        self._measured_input = self.DeclareVectorInputPort("measured_state", self._nx)

    def _declare_estimated_state(self, calc, tickets) -> None:
        """The ``estimated_state`` output, computed by ``calc`` from ``tickets`` and the
        measured state."""
        self._estimated_output = self.DeclareVectorOutputPort(
            "estimated_state",
            self._nx,
            calc,
            prerequisites_of_calc={*tickets, self._measured_input.ticket()},
        )

    def get_measured_state_input_port(self):
        return self._measured_input

    def get_estimated_state_output_port(self):
        return self._estimated_output

    @property
    def period(self) -> float:
        """h [s]: the sample period."""
        return self._period
