"""After the grasp (issue #31, points 4 and 5): the controller's model takes the held object,
the hold law stops the object's motion relative to the base, and the stack then turns as one
rigid body with the momentum it had (``detumble``, ``detumble_parts``)."""

import dataclasses
import functools

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import DiagramBuilder

from ffsat_drake.analysis.metrics import detumble_time, summarize
from ffsat_drake.builders import make_robot_plant
from ffsat_drake.capture import APPROACH, DETUMBLE, GRASP, HOLD, add_capture_plant
from ffsat_drake.config import (
    Capture,
    ConfigError,
    IoDecoupling,
    ReactionWheels,
    Scenario,
    Target,
    load_scenarios,
    scenario_to_dict,
    without_neutral,
)
from ffsat_drake.detumble import DetumbleLaw, HeldObjectModel, held_object_parameters
from ffsat_drake.identification import NUM_PARAMETERS
from ffsat_drake.plant import PACKAGE_NAME, make_satellite_plant, models_dir
from ffsat_drake.simulation import simulate
from ffsat_drake.target import default_target_file

BOX = str(default_target_file())
#: The shipped box (models/target_box.sdf): 20 kg, principal moments about its centre along T,
#: the handle frame H at p_TH = (-0.25, 0, 0) m with T's axes.
BOX_MASS, BOX_INERTIA, P_TH = 20.0, np.diag([0.13, 0.20, 0.25]) * 20 / 12, np.array([-0.25, 0, 0])


def _box():
    plant = MultibodyPlant(0.0)
    (instance,) = Parser(plant).AddModels(BOX)
    plant.Finalize()
    body = plant.GetBodyByName("target", instance)
    return body.default_spatial_inertia(), plant.GetFrameByName("handle").GetFixedPoseInBodyFrame()


def _parallel_axis(mass, I_cm, p_cm):
    """The rotational inertia about a point from which the centre of mass is at ``p_cm``."""
    return I_cm + mass * (p_cm @ p_cm * np.eye(3) - np.outer(p_cm, p_cm))


@pytest.mark.parametrize("error", [0.0, 0.1, -0.1])
def test_the_held_object_is_the_box_about_its_handle_in_the_handles_axes(error):
    """π from the file's mass properties against the solid-box figures and the parallel-axis
    theorem in numpy: the centre of mass at -p_TH from H, the inertia about H's origin; an
    inertia error scales the central inertia only (mass and centre of mass exact)."""
    M_TTo_T, X_TH = _box()
    np.testing.assert_allclose(X_TH.translation(), P_TH, atol=0)
    pi = held_object_parameters(M_TTo_T, X_TH, inertia_error=error)
    c = -P_TH  # the box's centre from H, in H (H has T's axes)
    I_o = _parallel_axis(BOX_MASS, (1 + error) * BOX_INERTIA, c)
    expected = [BOX_MASS, *(BOX_MASS * c), *np.diag(I_o), I_o[0, 1], I_o[0, 2], I_o[1, 2]]
    np.testing.assert_allclose(pi, expected, rtol=1e-14, atol=1e-14)


def test_a_turned_handle_reexpresses_the_inertia():
    """A grapple frame turned 90° about Z_T: the moments about X_H and Y_H swap."""
    M_TTo_T, _ = _box()
    X_TH = RigidTransform(RollPitchYaw(0, 0, np.pi / 2), P_TH)
    pi = held_object_parameters(M_TTo_T, X_TH)
    I_T = _parallel_axis(BOX_MASS, BOX_INERTIA, -P_TH)
    R_TH = X_TH.rotation().matrix()
    I_H = R_TH.T @ I_T @ R_TH
    np.testing.assert_allclose(pi[4:7], np.diag(I_H), rtol=1e-14)
    np.testing.assert_allclose(pi[1:4], BOX_MASS * R_TH.T @ -P_TH, atol=1e-14)


def test_the_model_holds_no_object_before_the_grasp_and_the_object_from_it():
    pi = np.arange(1.0, NUM_PARAMETERS + 1)
    model = HeldObjectModel(parameters=pi)
    context = model.CreateDefaultContext()
    for phase, held in ((APPROACH, False), (GRASP, True), (DETUMBLE, True), (HOLD, True)):
        model.GetInputPort("phase").FixValue(context, [phase])
        out = model.GetOutputPort("payload_model").Eval(context)
        assert np.isnan(out).all() if not held else np.array_equal(out, pi)


def _stack_with_box_welded():
    """An independent model of the held stack: the robot with the box welded at the end
    effector (H on E, axes aligned), as one plant (its velocities are the robot's)."""

    def weld_box(plant):
        parser = Parser(plant)
        parser.package_map().Add(PACKAGE_NAME, str(models_dir()))
        (box,) = parser.AddModels(BOX)
        plant.WeldFrames(plant.GetFrameByName("end_effector"), plant.GetFrameByName("handle", box))

    return make_satellite_plant(before_finalize=weld_box)


def test_the_hold_law_makes_the_joints_accelerate_as_it_asks_on_the_welded_stack():
    """At a tumbling state, the law's torque applied to an independent plant (the box welded
    at the end effector) gives q̈ = −Kd q̇ − Kp (q − q_hold) to rounding: its model with the
    held object's π is the welded stack."""
    plant = make_satellite_plant()
    law = DetumbleLaw(plant=plant, frame="end_effector", bandwidth=3.0, period=1e-3)
    context = law.CreateDefaultContext()
    rng = np.random.default_rng(31)
    q = plant.GetPositions(plant.CreateDefaultContext())
    q[7:] += rng.uniform(-0.5, 0.5, 3)
    v = rng.uniform(-0.2, 0.2, plant.num_velocities())
    q_hold = q[7:] + rng.uniform(-0.05, 0.05, 3)
    law.GetInputPort("estimated_state").FixValue(context, np.concatenate([q, v]))
    law.GetInputPort("approach_actuation").FixValue(context, np.full(3, 7.0))
    law.GetInputPort("payload_model").FixValue(context, held_object_parameters(*_box()))
    context.SetDiscreteState(0, q_hold)
    law.GetInputPort("phase").FixValue(context, [APPROACH])
    assert np.array_equal(law.GetOutputPort("actuation").Eval(context), np.full(3, 7.0))
    law.GetInputPort("phase").FixValue(context, [DETUMBLE])
    u = law.GetOutputPort("actuation").Eval(context)
    stack = _stack_with_box_welded()
    sc = stack.CreateDefaultContext()
    stack.SetPositions(sc, q)
    stack.SetVelocities(sc, v)
    M, c = stack.CalcMassMatrix(sc), stack.CalcBiasTerm(sc)
    vdot = np.linalg.solve(M, stack.MakeActuationMatrix() @ u - c)
    expected = -6.0 * v[6:] - 9.0 * (q[7:] - q_hold)
    np.testing.assert_allclose(vdot[6:], expected, rtol=0, atol=1e-10 * np.abs(expected).max())


def spinning_box(rate_deg: float, *, duration: float, bandwidth: float = 40.0, **changes):
    """The paper's robot at rest with the box's handle on its end effector (axes aligned), the
    box spinning at ``rate_deg`` [deg/s] about a skew axis with its handle's origin at rest:
    the weld switches on after the first step, at a zero gap and speed."""
    scenario = Scenario()
    plant = make_robot_plant(scenario)
    X_WE = plant.GetFrameByName("end_effector").CalcPoseInWorld(plant.CreateDefaultContext())
    R_WE = X_WE.rotation().matrix()
    p_WT = X_WE.translation() - R_WE @ P_TH
    w = np.radians(rate_deg) * np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    v_WT = -np.cross(w, X_WE.translation() - p_WT)
    return dataclasses.replace(
        scenario,
        id=80,
        duration=duration,
        controller=IoDecoupling(kp=100.0, kd=20.0),
        capture=Capture(hold_bandwidth=bandwidth),
        target=Target(
            model_file=BOX,
            position=p_WT.tolist(),
            rpy=X_WE.rotation().ToRollPitchYaw().vector().tolist(),
            velocity=v_WT.tolist(),
            angular_velocity=w.tolist(),
        ),
        **changes,
    )


def composite_inertia_and_rates(q, v):
    """(I_stack about the system's centre of mass, world; L about it; every body's ω_WB) of the
    capture plant at (q, v), summed in numpy from each body's mass, centre of mass, central
    inertia and velocity (the parallel-axis theorem)."""
    plant = add_capture_plant(DiagramBuilder()).plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    m, c, inertias, w, vc = [], [], [], [], []
    for i in range(1, plant.num_bodies()):
        body = plant.get_body(BodyIndex(i))
        M = body.CalcSpatialInertiaInBodyFrame(context)
        if M.get_mass() == 0:
            continue
        X, V = body.EvalPoseInWorld(context), body.EvalSpatialVelocityInWorld(context)
        R = X.rotation().matrix()
        p_cm = R @ M.get_com()
        I_cm = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        m.append(M.get_mass())
        c.append(X.translation() + p_cm)
        inertias.append(R @ I_cm @ R.T)
        w.append(V.rotational())
        vc.append(V.translational() + np.cross(V.rotational(), p_cm))
    m, c = np.array(m), np.array(c)
    d = c - (m[:, None] * c).sum(axis=0) / m.sum()
    I_stack = sum(_parallel_axis(mi, Ii, di) for mi, Ii, di in zip(m, inertias, d, strict=True))
    L = sum(
        Ii @ wi + mi * np.cross(di, vi)
        for mi, Ii, di, wi, vi in zip(m, inertias, d, w, vc, strict=True)
    )
    return I_stack, L, np.array(w)


#: The stack's momentum change after the grasp allowed (kg m²/s, kg m/s): measured 1.5e-7 at
#: the 1 ms step over 1 s and 7.3e-8 at 0.5 ms (first order in the step: the discrete SAP
#: plant's), of |L| = 0.85 kg m²/s; twice the 1 ms figure.
MOMENTUM_TOLERANCE = 3e-7


def test_without_wheels_the_joints_stop_and_the_stack_turns_rigidly_with_its_momentum():
    """The box at 5 deg/s caught at rest: the hold law stops the joints (|q̇_r| falls from 2e-2
    to below 1e-8 rad/s in 0.5 s at ω_n = 40 rad/s), every body then turns with the base's ω
    (a rigid stack), the spatial momentum stays what it was after the grasp (to the SAP
    plant's first-order drift, :data:`MOMENTUM_TOLERANCE`), and the stack's rate is
    I_stack⁻¹ L, I_stack the composite inertia at the final configuration summed in numpy
    (measured to 2e-6 of |ω|; bound 1e-5). The phases move approach -> grasp -> detumble ->
    hold, and the controller's model holds the box from the grasp on (``held_object``)."""
    scenario = spinning_box(5.0, duration=0.5)
    results = simulate(scenario)
    phase = results["phase"]
    assert results["capture_event"][0] < scenario.capture.time_step  # caught at once
    assert (
        set(np.unique(phase)) == {APPROACH, GRASP, DETUMBLE, HOLD} and (np.diff(phase) >= 0).all()
    )
    held = results["held_object"]
    assert np.isnan(held[phase == APPROACH]).all()
    np.testing.assert_array_equal(
        held[phase >= GRASP], np.tile(held_object_parameters(*_box()), ((phase >= GRASP).sum(), 1))
    )
    joint_rates = np.abs(results["v"][:, 6:9]).max(axis=1)
    assert joint_rates[1] > 1e-3 and joint_rates[-1] < 1e-8
    after = results["momentum"][1:]
    assert np.abs(after - after[0]).max() < MOMENTUM_TOLERANCE
    I_stack, L, omegas = composite_inertia_and_rates(results["q"][-1], results["v"][-1])
    np.testing.assert_allclose(L, results["momentum"][-1, :3], rtol=1e-9)  # the same momentum
    omega = results["v"][-1, :3]
    assert np.abs(omegas - omega).max() < 1e-8  # every body turns as the base does
    assert np.linalg.norm(omega - np.linalg.solve(I_stack, after[0, :3])) < 1e-5 * np.linalg.norm(
        omega
    )


def test_the_new_capture_fields_leave_a_target_runs_key_as_it_was():
    """``capture.inertia_error``, ``hold_bandwidth`` and ``detumble_threshold`` at their
    defaults are left out of the run key's data (``without_neutral``): a capture campaign
    begun before them keeps its keys; set, they are in it."""

    def key_data(capture):
        scenario = dataclasses.replace(spinning_box(5.0, duration=0.1), capture=capture)
        return without_neutral(scenario_to_dict(scenario)).get("capture")

    assert key_data(Capture()) is None
    assert set(key_data(Capture(contact="hydroelastic"))) == {"grasp", "contact", "time_step"}
    changed = key_data(Capture(inertia_error=0.1, hold_bandwidth=3.0, detumble_threshold=0.1))
    assert {"inertia_error", "hold_bandwidth", "detumble_threshold"} <= set(changed)


@pytest.mark.parametrize(
    "field, value, expected",
    [
        ("hold_bandwidth", 0, "capture.hold_bandwidth = 0.0: must be a finite number > 0 [rad/s]"),
        ("inertia_error", -1, "capture.inertia_error = -1.0: must be a finite number > -1"),
        ("detumble_threshold", 20, "capture.detumble_threshold = 20.0: must be"),
    ],
)
def test_a_bad_detumble_field_is_one_error_naming_it(tmp_path, field, value, expected):
    path = tmp_path / "capture.yaml"
    path.write_text(
        f"scenario_80:\n  target: {{model_file: {BOX}}}\n  capture: {{{field}: {value}}}\n",
        encoding="utf-8",
    )
    with pytest.raises(ConfigError) as info:
        load_scenarios(path)
    assert expected in str(info.value) and "\n" not in str(info.value), str(info.value)


#: The paper_wheels robot's wheels (models/paper_wheels_scenarios.yaml) with a lower torque
#: limit, which the hold law's first demand (about 13 N m) passes: the limit acts.
WHEELS = ReactionWheels(
    axes=[[1, 0, 0], [0, 1, 0], [0, 0, 1]], inertia=0.05, max_torque=5.0, max_speed=600.0
)


def _initial_momentum(scenario) -> np.ndarray:
    """The stack's angular momentum about the system's centre of mass at t = 0, in numpy from
    the target's initial state (the robot at rest): I_W ω + m (p_cm − p_c) × v_cm."""
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    robot_mass = plant.CalcTotalMass(context)
    p_robot = plant.CalcCenterOfMassPositionInWorld(context)
    target = scenario.target
    R_WT = RollPitchYaw(target.rpy).ToRotationMatrix().matrix()
    w, v_T = np.asarray(target.angular_velocity), np.asarray(target.velocity)
    p_cm = np.asarray(target.position)  # the box's origin is its centre of mass
    p_c = (robot_mass * p_robot + BOX_MASS * p_cm) / (robot_mass + BOX_MASS)
    return R_WT @ BOX_INERTIA @ R_WT.T @ w + BOX_MASS * np.cross(p_cm - p_c, v_T)


@pytest.mark.parametrize("base_task", ["none", pytest.param("attitude", marks=pytest.mark.slow)])
def test_with_wheels_the_stack_stops_and_the_wheels_take_its_momentum(base_task):
    """The box at 5 deg/s caught at once by the robot with three wheels (the base free, or its
    attitude held by the approach law): after the grasp the hold law damps the base's rate
    through the wheels (and holds the joints), the stack's angular velocity falls from
    0.27 deg/s to below 1e-6 deg/s within 1 s, the wheels'
    torque never passes its 5 N m limit though the law asks more at first (the limit acts),
    and the wheels' spin, Σ J a_i ω_i in world, is then the stack's angular momentum at t = 0,
    computed in numpy from the box's initial state (to 1e-5 of itself: measured 2.1e-6, the
    joints' last motion, 1.5e-8 rad/s, and the SAP plant's drift)."""
    scenario = spinning_box(5.0, duration=1.0, bandwidth=20.0, reaction_wheels=WHEELS,
                            base_task=base_task)  # fmt: skip
    results = simulate(scenario)
    rate = np.degrees(np.linalg.norm(results["v"][:, :3], axis=1))
    assert rate[1] > 0.1 and rate[-1] < 1e-6
    wheel_torque = results["u"][:, -3:]
    assert np.abs(wheel_torque).max() <= WHEELS.max_torque
    assert results["wheel_at_limit"][1:].any()  # the hold law's demand was cut
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, results["q"][-1, : plant.num_positions()])
    R_WB = plant.GetBodyByName("base").EvalPoseInWorld(context).rotation().matrix()
    h_wheels = WHEELS.inertia * R_WB @ np.asarray(WHEELS.axes).T @ results["wheel_speed"][-1]
    L0 = _initial_momentum(scenario)
    np.testing.assert_allclose(results["momentum"][0, :3], L0, rtol=1e-12)
    np.testing.assert_allclose(h_wheels, L0, rtol=0, atol=1e-5 * np.linalg.norm(L0))


def test_with_wheels_the_controller_reads_the_robots_share_of_the_state_in_its_order():
    """The capture plant carries the wheels (``builders.robot_args``' hook): the robot's share
    of its state has the names of a plant of the robot with its wheels alone, in that order."""
    from ffsat_drake.capture_parts import robot_state_selection  # noqa: PLC0415
    from ffsat_drake.simulation import build_diagram  # noqa: PLC0415

    scenario = spinning_box(5.0, duration=0.1, reaction_wheels=WHEELS, base_task="attitude")
    built = build_diagram(scenario)
    names = np.array(built.plant.GetStateNames(add_model_instance_prefix=False))
    D = robot_state_selection(built.plant, built.capture.target_body)
    robot = make_robot_plant(scenario).GetStateNames(add_model_instance_prefix=False)
    assert [names[np.flatnonzero(row)[0]] for row in D] == robot
    assert built.plant.num_actuators() == 6


@pytest.mark.parametrize(
    "rate, t_grasp, expected",
    [
        ([5.0, 5.0, 0.002, 0.001, 0.0], 0.1, 0.1),  # below from t = 0.2 s on
        ([5.0, 0.001, 0.02, 0.001, 0.0], 0.1, 0.2),  # back above at 0.3 s: from 0.4 s on
        ([0.0, 0.0, 0.0, 0.0, 0.0], 0.2, 0.0),  # below at the grasp already
        ([0.0, 0.0, 0.0, 0.0, 0.5], 0.1, np.nan),  # above at the end
        ([5.0, 0.0, 0.0, 0.0, 0.0], np.nan, np.nan),  # no grasp
    ],
)
def test_the_detumble_time_is_when_the_rate_stays_below_the_threshold(rate, t_grasp, expected):
    t = np.arange(5) * 0.1
    got = detumble_time(t, np.array(rate), t_grasp, 0.01)
    assert got == pytest.approx(expected, abs=1e-15, nan_ok=True)


def test_a_wheel_run_summary_has_the_detumble_time_and_the_peaks():
    """summarize on a short wheel run: detumble_time is the logged rate's last crossing of the
    threshold after the grasp, recomputed here from v and t; the base's peak rate and the
    wheels' peaks (WHEEL_METRICS) are the logs' maxima."""
    scenario = spinning_box(5.0, duration=0.4, bandwidth=20.0, reaction_wheels=WHEELS)
    results = simulate(scenario)
    summary = summarize(results, steady_fraction=scenario.steady_fraction)
    rate = np.degrees(np.linalg.norm(results["v"][:, :3], axis=1))
    below = rate < scenario.capture.detumble_threshold
    last_above = np.flatnonzero(~below)[-1]
    assert below[-1] and 0 < last_above < len(rate) - 1
    t_grasp = results["capture_event"][0]
    assert summary["detumble_time"] == results["t"][last_above + 1] - t_grasp
    assert summary["peak_base_rate"] == rate.max() > 0.1
    assert summary["max_wheel_torque"] == np.abs(results["u"][:, -3:]).max() == WHEELS.max_torque
    assert summary["captured"] == 1.0 and results["phase"][-1] >= DETUMBLE


def _run_to(scenario, t: float):
    """The built diagram and its simulator advanced to ``t`` with the parts' monitors (as
    ``simulate`` runs them), for reading the systems' contexts."""
    from ffsat_drake.simulation import _all_monitors, build_diagram, make_simulator  # noqa: PLC0415

    built = build_diagram(scenario)
    simulator = make_simulator(built, scenario)
    simulator.set_monitor(functools.partial(_all_monitors, built.monitors))
    simulator.Initialize()
    simulator.AdvanceTo(t)
    return built, simulator.get_context()


def test_the_controllers_models_hold_the_welded_stack_after_the_grasp():
    """After the grasp the approach law's and the hold law's models of the end effector's body
    are the simulated stack's: the body with the box about the body's origin, from Drake's
    CalcSpatialInertia over both bodies of the welded capture plant (the weld holds H on E to
    < 1e-6 m: relative 1e-5). With ``inertia_error`` 0.1 the model's box inertia is 1.1 times
    the true one (mass exact): the logged ``held_object`` is that π."""
    scenario = spinning_box(5.0, duration=0.05)
    built, root = _run_to(scenario, 0.05)
    plant = built.plant
    context = plant.GetMyContextFromRoot(root)
    link = plant.GetFrameByName("end_effector").body()
    true = plant.CalcSpatialInertia(
        context, link.body_frame(), [link.index(), built.capture.target_body.index()]
    )
    controller = built.diagram.GetSubsystemByName("controller")
    law = built.diagram.GetSubsystemByName("detumble_law")
    models = [
        controller._workspace_cache.Eval(controller.GetMyContextFromRoot(root)).plant_context,
        law._model.Eval(law.GetMyContextFromRoot(root)).context,
    ]
    law.GetOutputPort("actuation").Eval(law.GetMyContextFromRoot(root))  # applies its model
    for model, system in zip(models, (controller, law), strict=True):
        model_plant = system._plant
        M = model_plant.GetFrameByName("end_effector").body().CalcSpatialInertiaInBodyFrame(model)
        np.testing.assert_allclose(M.get_mass(), true.get_mass(), rtol=1e-14)
        np.testing.assert_allclose(M.CopyToFullMatrix6(), true.CopyToFullMatrix6(), rtol=0,
                                   atol=1e-5 * np.abs(true.CopyToFullMatrix6()).max())  # fmt: skip
    erred = dataclasses.replace(scenario, capture=Capture(hold_bandwidth=40.0, inertia_error=0.1))
    results = simulate(erred)
    held = results["held_object"][-1]
    exact = held_object_parameters(*_box())
    np.testing.assert_array_equal(held[:4], exact[:4])
    np.testing.assert_allclose(held, held_object_parameters(*_box(), inertia_error=0.1), rtol=1e-15)


def test_a_kalman_filter_with_a_target_is_refused_in_one_line(tmp_path):
    """Its model is the robot alone and it reads the approach law's torque: after the grasp it
    would estimate with neither the object nor the torque applied."""
    path = tmp_path / "capture.yaml"
    path.write_text(
        f"scenario_80:\n  target: {{model_file: {BOX}}}\n  compensation: !Kalman {{}}\n",
        encoding="utf-8",
    )
    with pytest.raises(ConfigError) as info:
        load_scenarios(path)
    message = str(info.value)
    assert "compensation = '!Kalman': with a target is not built yet: its model" in message
    assert "\n" not in message


@pytest.mark.slow  # 1 s simulated with wheels
def test_an_object_known_to_ten_percent_is_still_held_and_detumbled():
    """The controller's model with the box's inertia 10 % high (``capture.inertia_error``): the
    hold law is no longer exact, but its Kp term holds the joints against the model's error,
    so the joints still stop (measured 9.9e-9 rad/s after 1 s; 2.5e-9 without wheels) and the
    wheels still stop the stack (1.2e-7 deg/s) and the phase reaches hold."""
    scenario = spinning_box(5.0, duration=1.0, bandwidth=20.0, reaction_wheels=WHEELS)
    scenario.capture = Capture(hold_bandwidth=20.0, inertia_error=0.1)
    results = simulate(scenario)
    assert np.abs(results["v"][-1, 6:9]).max() < 1e-7
    assert np.degrees(np.linalg.norm(results["v"][-1, :3])) < 1e-5
    assert results["phase"][-1] == HOLD
