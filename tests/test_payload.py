"""The controller's model is not the plant: a captured payload (``plant.attach_payload``) and
relative mass-property errors (``plant.scale_mass_properties``). The composite body against a
plant with the payload as a real welded body (Drake's own weld), the scaled masses against
numpy, the true system's momentum and COM conserved with an unknown payload, a known payload's
closed-loop error against the closed form of ë + Kd ė + Kp e = 0, and the configuration."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from scripts import load_script

from ffsat_drake.builders import make_robot_plant, model_context
from ffsat_drake.campaigns.plan import run_key
from ffsat_drake.config import (
    ConfigError,
    IoDecoupling,
    ModelErrors,
    Payload,
    load_scenarios,
    scenario_to_dict,
    validate,
    without_neutral,
)
from ffsat_drake.plant import (
    ModelError,
    attach_payload,
    base_body_of,
    default_model_file,
    make_satellite_plant,
    robot_bodies,
    scale_mass_properties,
)
from ffsat_drake.simulation import check_scenario, simulate

MASS, INERTIA, OFFSET = 12.0, [0.3, 0.5, 0.6], [0.15, -0.05, 0.02]


def _welded_plant() -> MultibodyPlant:
    """The paper's robot with the payload as a body of its own welded at the end effector
    (its frame P at the payload's centre of mass, axes along E's)."""
    plant = MultibodyPlant(0.0)
    (robot,) = Parser(plant).AddModels(str(default_model_file()))
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    body = plant.AddRigidBody(
        "payload",
        robot,
        SpatialInertia.MakeFromCentralInertia(MASS, np.zeros(3), RotationalInertia(*INERTIA)),
    )
    X_EP = RigidTransform(np.array(OFFSET))
    plant.WeldFrames(plant.GetFrameByName("end_effector"), body.body_frame(), X_EP)
    plant.Finalize()
    return plant


def test_composite_body_is_the_welded_payload():
    """At 20 random states the mass matrix, COM and total mass of the composite (one context
    parameter changed) equal those of a plant with a welded payload body (≤ 1e-12 relative)."""
    welded, composite = _welded_plant(), make_satellite_plant()
    w_context, c_context = welded.CreateDefaultContext(), composite.CreateDefaultContext()
    attach_payload(
        composite, c_context, frame="end_effector", mass=MASS, inertia=INERTIA, offset=OFFSET
    )
    total = sum(b.default_mass() for b in robot_bodies(make_satellite_plant())) + MASS
    assert composite.CalcTotalMass(c_context) == pytest.approx(total, rel=1e-14)
    assert welded.CalcTotalMass(w_context) == pytest.approx(total, rel=1e-14)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.normal(size=composite.num_multibody_states())
        x[:4] /= np.linalg.norm(x[:4])
        welded.SetPositionsAndVelocities(w_context, x)
        composite.SetPositionsAndVelocities(c_context, x)
        M_w, M_c = welded.CalcMassMatrix(w_context), composite.CalcMassMatrix(c_context)
        assert np.abs(M_c - M_w).max() <= 1e-12 * np.abs(M_w).max()
        com_w = welded.CalcCenterOfMassPositionInWorld(w_context)
        com_c = composite.CalcCenterOfMassPositionInWorld(c_context)
        assert np.abs(com_c - com_w).max() <= 1e-12


def test_scaled_mass_properties_against_numpy():
    """Each body's mass is (1 + ε_m) times the model's, its central inertia (1 + ε_I) times, its
    COM unchanged (numpy from the default spatial inertias)."""
    plant = make_satellite_plant()
    context = plant.CreateDefaultContext()
    errors = {"base_mass": 0.05, "base_inertia": -0.05, "link_mass": 0.1, "link_inertia": 0.2}
    scale_mass_properties(plant, context, **errors)
    base = base_body_of(plant)
    for body in robot_bodies(plant):
        kind = "base" if body.index() == base.index() else "link"
        M0 = body.default_spatial_inertia()
        M = body.CalcSpatialInertiaInBodyFrame(context)
        assert M.get_mass() == pytest.approx(M0.get_mass() * (1 + errors[f"{kind}_mass"]))
        assert np.array_equal(M.get_com(), M0.get_com())
        c = M0.get_com()
        # I_Bcm = I_Bo - m (|c|² 1 - c cᵀ) (parallel axes), in numpy.
        shift = np.dot(c, c) * np.eye(3) - np.outer(c, c)
        I0 = M0.CalcRotationalInertia().CopyToFullMatrix3() - M0.get_mass() * shift
        I1 = M.CalcRotationalInertia().CopyToFullMatrix3() - M.get_mass() * shift
        np.testing.assert_allclose(I1, I0 * (1 + errors[f"{kind}_inertia"]), rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match=r"link_mass = -1.0; expected a relative error > -1"):
        scale_mass_properties(plant, context, link_mass=-1.0)


def _noiseless(paper, **changes):
    return validate(dataclasses.replace(paper[0], duration=3.0, **changes))


def test_unknown_payload_conserves_the_true_momentum_and_com(paper):
    """10 % of the base's mass, unknown to the controller: the true system (payload included)
    keeps zero momentum and its COM (the run's integration error, ≤ 1e-9). (25 % makes the
    paper's loop diverge within 3 s: the unknown tip mass cuts its gain and the model's bias
    terms are wrong; the payload study measures where.)"""
    base_mass = base_body_of(make_robot_plant(paper[0])).default_mass()
    payload = Payload(mass=0.1 * base_mass, inertia=INERTIA, offset=OFFSET)
    r = simulate(_noiseless(paper, payload=payload))
    assert np.abs(r["momentum"]).max() < 1e-9
    assert np.abs(r["com"] - r["com"][0]).max() < 1e-9
    exact = simulate(_noiseless(paper))
    # The COM starts elsewhere: the payload is part of the system.
    assert np.abs(r["com"][0] - exact["com"][0]).max() > 1e-3


def _closed_form_deviation(r, kp, kd):
    """max |e(t) - e_exact(t)| with e_exact solving ë + kd ė + kp e = 0 from the run's e(0), ė(0)
    (per axis, scalar gains: z(t) = exp(At) z(0) by eigen-decomposition)."""
    A = np.array([[0.0, 1.0], [-kp, -kd]])
    lam, V = np.linalg.eig(A)
    t, e, e_dot = r["t"], r["e"], r["e_dot"]
    worst = 0.0
    for axis in range(e.shape[1]):
        c = np.linalg.solve(V, [e[0, axis], e_dot[0, axis]])
        exact = np.real((V[0] * c) @ np.exp(np.outer(lam, t)))
        worst = max(worst, np.abs(e[:, axis] - exact).max())
    return worst


def test_known_payload_keeps_the_closed_form_and_an_unknown_one_leaves_it(paper):
    """The paper's continuous law (exact feedback linearisation): with the payload in its model
    the error follows the closed form as without a payload (both within 1e-6 m: the integrator's
    error); unknown, the model error pushes it off by orders of magnitude more."""
    controller = IoDecoupling(mode="continuous")
    payload = Payload(mass=2.0, inertia=INERTIA, offset=OFFSET)
    runs = {
        "exact": simulate(_noiseless(paper, controller=controller)),
        "known": simulate(
            _noiseless(
                paper, controller=controller, payload=dataclasses.replace(payload, known=True)
            )
        ),
        "unknown": simulate(_noiseless(paper, controller=controller, payload=payload)),
    }
    deviation = {k: _closed_form_deviation(r, 10.0, 50.0) for k, r in runs.items()}
    assert deviation["exact"] < 1e-6 and deviation["known"] < 1e-6
    assert deviation["unknown"] > 1e3 * deviation["known"]


def test_model_error_is_the_controllers_only(paper):
    """A model error changes what the controller sees, not the plant: the true system conserves
    momentum; the continuous law leaves the closed form; model_context is None when exact."""
    assert model_context(paper[0], make_satellite_plant()) is None
    errors = ModelErrors(base_mass=0.2, link_inertia=-0.2)
    r = simulate(_noiseless(paper, controller=IoDecoupling(mode="continuous"), model_error=errors))
    assert np.abs(r["momentum"]).max() < 1e-9
    # Measured 2.6e-5 m: ten times beyond the 1e-6 m within which the exact model stays.
    assert _closed_form_deviation(r, 10.0, 50.0) > 1e-5
    context = model_context(
        dataclasses.replace(paper[0], model_error=errors), make_satellite_plant()
    )
    base = base_body_of(make_satellite_plant())
    assert base.get_mass(context) == pytest.approx(1.2 * base.default_mass())


def test_config(tmp_path, paper):
    path = tmp_path / "payload.yaml"
    path.write_text(
        "scenario_43:\n"
        "  payload: {mass: 10.0, inertia: [0.1, 0.1, 0.1], offset: [0.05, 0, 0], known: false}\n"
        "  model_error: {base_mass: 0.05, base_inertia: -0.05, link_mass: 0.1}\n",
        "utf-8",
    )
    s = load_scenarios(path)[43]
    assert s.payload == Payload(mass=10.0, inertia=[0.1] * 3, offset=[0.05, 0.0, 0.0])
    assert s.model_error == ModelErrors(base_mass=0.05, base_inertia=-0.05, link_mass=0.1)
    data = without_neutral(scenario_to_dict(paper[4]))
    assert "payload" not in data and "model_error" not in data
    assert run_key(dataclasses.replace(paper[4], payload=Payload(mass=1.0))) != run_key(paper[4])
    for change, message in (
        ({"payload": Payload(mass=-1.0)}, r"payload.mass = -1.0: must be a finite number >= 0"),
        (
            {"payload": Payload(mass=1.0, inertia=[1.0, 0.1, 0.1])},
            r"payload.inertia = \[1.0, 0.1, 0.1\]: must be principal moments",
        ),
        ({"payload": Payload(known=1)}, r"payload.known = 1: must be true, false or 'identified'"),
        (
            {"model_error": ModelErrors(link_mass=-1.0)},
            r"model_error.link_mass = -1.0: must be a finite number > -1",
        ),
    ):
        with pytest.raises(ConfigError, match=message):
            validate(dataclasses.replace(paper[0], **change))
    with pytest.raises(ModelError, match=r"payload.frame = 'gripper': the model has no such frame"):
        check_scenario(dataclasses.replace(paper[0], payload=Payload(mass=1.0, frame="gripper")))


def test_acceleration_gain_is_what_the_plant_does_with_the_controllers_command(paper):
    """Γ = Ḡ Ḡ_model⁻¹ (``GeneralizedJacobian.acceleration_gain``): two commands of the paper's
    controller (its model without the payload) that differ only in ÿ_d by Δv give torques
    whose task accelerations in Drake's forward dynamics of the true plant (payload attached)
    differ by Γ Δv; Γ = I for a known payload. And the payload study's prediction: Γ's smallest
    eigenvalue falls from 1 and turns negative between 7 and 10.5 kg (20-30 % of the base)."""
    from ffsat_drake.builders import apply_payload, make_controller
    from ffsat_drake.gjm import GeneralizedJacobian

    rng = np.random.default_rng(21)
    for known in (False, True):
        payload = Payload(mass=3.5, inertia=[0.05] * 3, offset=[0.1, 0.0, 0.0], known=known)
        scenario = dataclasses.replace(paper[0], payload=payload)
        controller = make_controller(scenario)
        plant = make_robot_plant(scenario)
        true = plant.CreateDefaultContext()
        apply_payload(scenario, plant, true)
        x = plant.GetPositionsAndVelocities(true)
        x[plant.num_positions() + 6 :] = rng.uniform(-0.2, 0.2, 3)  # joint rates
        plant.SetPositionsAndVelocities(true, x)
        desired = np.concatenate([[2.0, 0.1, 0.0], [0.0, 0.3, 0.0], np.zeros(3)])
        dv = rng.uniform(-1.0, 1.0, 3)
        torques = [
            controller.calc_law(x, d)["u"]
            for d in (desired, desired + np.concatenate([np.zeros(6), dv]))
        ]
        accelerations = []
        for u in torques:
            plant.get_actuation_input_port().FixValue(true, u)
            vdot = plant.EvalTimeDerivatives(true).get_generalized_velocity().CopyToVector()
            J = GeneralizedJacobian(plant).task_jacobian(true)
            accelerations.append(J @ vdot)  # + J̇v, the same for both
        model = model_context(scenario, plant) or plant.CreateDefaultContext()
        gamma = GeneralizedJacobian(plant).acceleration_gain(true, model)
        np.testing.assert_allclose(accelerations[1] - accelerations[0], gamma @ dv, atol=1e-9)
        if known:
            np.testing.assert_allclose(gamma, np.eye(3), atol=1e-9)
        else:
            assert np.linalg.eigvals(gamma).real.min() < 0.1  # the heavier tip barely moves
    predict = load_script("studies/disturbances/predict_payload.py")
    stable = {p["mass"]: p["stable"] for p in predict.predictions([0.0, 7.0, 10.5])}
    assert stable == {0.0: True, 7.0: True, 10.5: False}
