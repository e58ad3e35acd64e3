"""The identification of a captured object's inertial parameters (``Scenario.identification``)
and the controller's model that takes its result (``Payload.known: identified``). Neutral
default: no identification, the paper's runs."""

from dataclasses import dataclass

from ffsat_drake.config.fields import _Normalised, _number

# No `from __future__ import annotations` here: yaml_load_typed reads the field types.

#: ``Payload.known``'s string value beside true and false: the controller's (and the Kalman
#: filter's) model of the payload is the identification's estimate from the window's end.
IDENTIFIED = "identified"


@dataclass
class NoIdentification:
    """No identification (the paper's, default)."""

    @property
    def window(self) -> tuple[float, float] | None:
        """(start, end) of the identification window [s]; None: none."""
        return None


@dataclass
class Momentum(_Normalised):
    """The held object's 10 inertial parameters from the conserved momentum, by instrumental
    variables (``identification.MomentumPayloadEstimator``), from the measured state (the
    joint sensor's and the base sensor's noise included) sampled every control period in the
    window, the instrument one ``noise.period`` earlier; during
    it a joint motion (``excitation.JointExcitation``, mapped into the task's reference)
    excites every parameter. ``simulation.check_scenario`` plans that motion and refuses one
    that leaves a parameter unobservable.

    Fields:
        start: the window's start [s].
        duration: its length [s]; the window must end within the run.
        excitation: the joint motion's amplitude a [rad] (each joint's |Δq| ≤ a; 0: none,
            which leaves every parameter unobservable and is refused).
    """

    start: float = _number(0.0, bound=">= 0", unit="s")
    duration: float = _number(10.0, bound="> 0", unit="s")
    excitation: float = _number(0.05, bound=">= 0", unit="rad", max=0.5)

    @property
    def window(self) -> tuple[float, float]:
        return self.start, self.start + self.duration
