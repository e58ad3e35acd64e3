"""A scenario with changes: another end effector's path (:func:`with_trajectory`), and the
command line's overrides (:func:`with_changes`: the law, the paper law's mode and gains, the
compensation, the noise scale), as ``run``, ``sweep`` and the campaign plan apply them."""

import dataclasses

from ffsat_drake.config.controllers import LAWS
from ffsat_drake.config.types import COMPENSATIONS, CircleTrajectory, Scenario


def with_trajectory(
    scenario: Scenario, trajectory: CircleTrajectory, *, index: int = 0
) -> Scenario:
    """``scenario`` with end effector ``index``'s desired path replaced by ``trajectory``."""
    end_effectors = list(scenario.robot.end_effectors)
    end_effectors[index] = dataclasses.replace(end_effectors[index], trajectory=trajectory)
    robot = dataclasses.replace(scenario.robot, end_effectors=end_effectors)
    return dataclasses.replace(scenario, robot=robot)


def with_changes(
    scenario: Scenario,
    *,
    seed: int | None = None,
    duration: float | None = None,
    law: str | None = None,
    mode: str | None = None,
    compensation: str | None = None,
    kp=None,
    kd=None,
    noise_scale: float | None = None,
) -> Scenario:
    """``scenario`` with the command line's overrides applied (None leaves a field as it is):
    the control ``law`` by its command-line name (:data:`LAWS`; a law the scenario already has
    keeps its settings, another starts from its defaults), then the paper law's ``mode`` and
    gains (``kp``, ``kd``: ignored by the baseline laws, whose gains have other units; they
    always run sampled), ``compensation`` by its command-line name (likewise), and
    ``noise_scale`` multiplying every noise amplitude. Not validated: that is
    ``config.validate``'s job, after."""
    changes = {k: v for k, v in (("seed", seed), ("duration", duration)) if v is not None}
    controller = scenario.controller
    if law is not None:
        kind = LAWS.get(law)
        if kind is None:
            controller = law  # validate reports it
        elif not isinstance(controller, kind):
            controller = kind()
    if hasattr(controller, "with_paper_overrides"):  # a law (an unknown name: validate says)
        controller = controller.with_paper_overrides(mode=mode, kp=kp, kd=kd)
    changes["controller"] = controller
    if compensation is not None:
        kind = COMPENSATIONS.get(compensation)
        if kind is None:
            changes["compensation"] = compensation  # validate reports it
        elif not isinstance(scenario.compensation, kind):
            changes["compensation"] = kind()
    if noise_scale is not None:
        noise = scenario.noise
        changes["noise"] = dataclasses.replace(
            noise,
            delta_q=noise.delta_q * noise_scale,
            delta_v=noise.delta_v * noise_scale,
            delta_u=noise.delta_u * noise_scale,
        )
    return dataclasses.replace(scenario, **changes)
