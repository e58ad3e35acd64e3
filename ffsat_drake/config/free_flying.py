"""The free-flying base's settings: its reaction wheels (``Scenario.reaction_wheels``) and
what of the base the controller holds (``Scenario.base_task``). Neutral defaults: no wheels and
no base task, the paper's free floating."""

from dataclasses import dataclass, field

from ffsat_drake.config.fields import _Normalised, _number

# No `from __future__ import annotations` here: yaml_load_typed reads the field types.


@dataclass
class ReactionWheels(_Normalised):
    """Reaction wheels in the base (``actuators.add_reaction_wheels``, limited by
    ``actuators.WheelLimits``): actuated joints of the plant after the arm's, so u, q, v and
    the joint names include them. No axes: no wheels (the paper's free floating).

    Fields:
        axes: one unit vector per wheel, its spin axis in the base frame ([]: none).
        inertia: each wheel's moment of inertia about its axis [kg m²].
        max_torque: each wheel's torque limit [N m].
        max_speed: each wheel's speed limit relative to the base [rad/s]: at it, no more
            torque in the direction that would spin it faster.
    """

    axes: list[list[float]] = field(default_factory=list, metadata={"unit_vectors": True})
    inertia: float = _number(0.05, bound="> 0", unit="kg m²")
    max_torque: float = _number(1.0, bound="> 0", unit="N m")
    max_speed: float = _number(600.0, bound="> 0", unit="rad/s")


#: ``Scenario.base_task``: what of the base the controller holds at its start, beside the end
#: effectors' tasks ("none": the paper's free floating).
BASE_TASKS = ("none", "attitude", "pose")
