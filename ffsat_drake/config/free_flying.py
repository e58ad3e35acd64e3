"""The free-flying base's settings: its reaction wheels (``Scenario.reaction_wheels``), its
thrusters (``Scenario.thrusters``) and what of the base the controller holds
(``Scenario.base_task``). Neutral defaults: no wheels, no thrusters and no base task, the
paper's free floating."""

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

#: The specific impulse of hydrazine monopropellant [s] (typical 220-230 s), the thrusters'
#: default (``actuators.HYDRAZINE_ISP``: the same number; here as a literal, so that reading a
#: configuration does not load the simulation's modules).
HYDRAZINE_ISP = 220.0


@dataclass
class ThrusterSet(_Normalised):
    """Thrusters fixed to the base (``actuators.Thrusters``, Drake's ``Propeller``), each
    pushing one way only, with the allocation of the base wrench they are asked for to
    non-negative bounded forces at the control ticks (``thrust_allocation``). No positions: no
    thrusters (the paper's free floating).

    The law commands the base wrench the wheels cannot make (:func:`thrust_rows`):
    the torque when the robot has no wheels, the force when ``base_task`` is "pose"; with
    ``unload_above`` > 0 the thrusters also unload the wheels (momentum management).

    Fields:
        positions: where each thruster acts on the base, in the base frame [m] ([]: none).
        directions: the unit direction of each thruster's force on the base (base frame).
        max_force: each thruster's largest force [N] (the smallest is 0), at most 1 MN.
        specific_impulse: Isp [s] of the propellant, for the logged ``propellant``
            (∫Σ F dt / (Isp g0)); default hydrazine's, 220 s; at most 1e5 s (ion engines
            reach 1e4).
        unload_above: momentum management: when a wheel's speed passes this fraction of
            ``reaction_wheels.max_speed``, the thrusters torque the base against the wheels'
            momentum (the wheels, holding the attitude, spin down) until every wheel is below
            half of it; 0: never (default).
        unload_rate: the rate [1/s] at which an unloading brings the wheels' momentum down
            (torque -unload_rate h_w, within what the thrusters can make), at most 1e3.
    """

    positions: list[list[float]] = field(default_factory=list)
    directions: list[list[float]] = field(default_factory=list, metadata={"unit_vectors": True})
    max_force: float = _number(2.0, bound="> 0", unit="N", max=1e6)
    specific_impulse: float = _number(HYDRAZINE_ISP, bound="> 0", unit="s", max=1e5)
    unload_above: float = _number(0.0, bound="[0, 1)")
    unload_rate: float = _number(0.5, bound="> 0", unit="1/s", max=1e3)


def thrust_rows(scenario) -> list[int]:
    """The rows of the base wrench [torque; force] (about the base's origin, in world) that the
    law of ``scenario`` (a ``Scenario``) commands of its thrusters: what the wheels cannot make
    of what the base task needs — the torque (0, 1, 2) for a base task on a robot without
    wheels, the force (3, 4, 5) for ``base_task`` "pose". Where there are wheels they hold the
    attitude without propellant, and the thrusters torque the base only to unload them. Empty
    without thrusters or without a base task."""
    if not scenario.thrusters.positions or scenario.base_task == "none":
        return []
    torque = [] if scenario.reaction_wheels.axes else [0, 1, 2]
    return torque + ([3, 4, 5] if scenario.base_task == "pose" else [])
