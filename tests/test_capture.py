"""Catching a tumbling object (ffsat_drake.target, ffsat_drake.capture): the shipped target
model, the torque-free prediction of its grapple frame against Drake simulating the object
alone, the measurement noise, and the weld grasp on a discrete SAP plant (momentum through
the grasp, the gap's momentum, the grasp wrench, the step's effect, detumbling by the arm)."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    AddMultibodyPlantSceneGraph,
    ContactModel,
    DiscreteContactApproximation,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import FixedOffsetFrame, RotationalInertia, SpatialInertia
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from ffsat_drake import capture as C
from ffsat_drake import plant as P
from ffsat_drake import target as T

#: RK3 at accuracy 1e-12 keeps the free body's state within ~1e-11 of the truth over 20 s.
ACCURATE = SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-12)
#: A fast tumble about no principal axis (the box's moments are 0.217, 0.333, 0.417 kg m²).
TUMBLE = dict(
    position=[2.2, 0.1, -0.05],
    rpy=[0.1, 0.2, 0.3],
    velocity=[0.01, -0.02, 0.005],
    angular_velocity=[0.3, 0.2, 0.5],
)


def _target_alone(*, builder=None, contact_model=None):
    """A continuous plant of the target alone (with a SceneGraph if ``builder`` is given)."""
    if builder is None:
        plant = MultibodyPlant(0.0)
    else:
        plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    if contact_model is not None:
        plant.set_contact_model(contact_model)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    T.add_target(plant)
    plant.Finalize()
    return plant


# --- The model ------------------------------------------------------------------------------


def test_the_shipped_box_has_the_mass_and_inertia_its_file_states():
    """The box formula, computed here from the stated sides, against what Drake parsed."""
    plant = _target_alone(builder=DiagramBuilder())  # with a SceneGraph, for the geometry
    body = plant.GetBodyByName(T.TARGET_BODY)
    m, (d, w, h) = 20.0, (0.4, 0.3, 0.2)
    M = body.default_spatial_inertia()
    assert M.get_mass() == m
    np.testing.assert_array_equal(M.get_com(), np.zeros(3))
    I_TTo_T = M.CalcRotationalInertia().CopyToFullMatrix3()
    np.testing.assert_allclose(
        I_TTo_T, np.diag([w**2 + h**2, d**2 + h**2, d**2 + w**2]) * m / 12, rtol=1e-15
    )
    assert body.is_floating_base_body()
    X_TH = plant.GetFrameByName(T.GRAPPLE_FRAME).GetFixedPoseInBodyFrame()
    np.testing.assert_array_equal(X_TH.translation(), [-0.25, 0, 0])
    # Collision geometry on the box and the handle, declared compliant for hydroelastic.
    sdf = ET.parse(T.default_target_file()).getroot()
    collisions = sdf.findall(".//collision")
    assert [c.get("name") for c in collisions] == ["box", "handle_bar"]
    assert len(plant.GetCollisionGeometriesForBody(body)) == 2


def test_the_target_has_compliant_hydroelastic_geometry():
    """With the hydroelastic contact model, Drake accepts the declarations (it builds the
    compliant meshes when the geometry is registered, and throws for a malformed one) and both
    shapes carry the file's compliant properties."""
    builder = DiagramBuilder()
    plant = _target_alone(builder=builder, contact_model=ContactModel.kHydroelastic)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    inspector = plant.get_geometry_query_input_port().Eval(plant_context).inspector()
    for geometry in plant.GetCollisionGeometriesForBody(plant.GetBodyByName("target")):
        properties = inspector.GetProximityProperties(geometry)
        assert properties.HasProperty("hydroelastic", "compliance_type")
        assert properties.GetProperty("hydroelastic", "hydroelastic_modulus") == 1e7
    results = plant.get_contact_results_output_port().Eval(plant_context)
    assert results.num_hydroelastic_contacts() == 0  # nothing touches the box


def test_set_target_state_sets_pose_and_twist_and_rejects_bad_values():
    plant = _target_alone()
    context = plant.CreateDefaultContext()
    T.set_target_state(plant, context, **TUMBLE)
    body = plant.GetBodyByName("target")
    X_WT = plant.EvalBodyPoseInWorld(context, body)
    V_WT = plant.EvalBodySpatialVelocityInWorld(context, body)
    np.testing.assert_allclose(X_WT.translation(), TUMBLE["position"], atol=1e-15)
    np.testing.assert_allclose(X_WT.rotation().ToRollPitchYaw().vector(), TUMBLE["rpy"], atol=1e-15)
    np.testing.assert_allclose(V_WT.rotational(), TUMBLE["angular_velocity"], atol=1e-15)
    np.testing.assert_allclose(V_WT.translational(), TUMBLE["velocity"], atol=1e-15)
    with pytest.raises(ValueError, match=r"^position = \[1, 2\]; expected three finite"):
        T.set_target_state(plant, context, position=[1, 2])
    with pytest.raises(ValueError, match="angular_velocity = .*nan"):
        T.set_target_state(plant, context, angular_velocity=[0, float("nan"), 0])


def test_add_target_names_a_missing_frame(tmp_path):
    plant = MultibodyPlant(0.0)
    with pytest.raises(ValueError, match="has no grapple_frame 'grip'"):
        T.add_target(plant, grapple_frame="grip")
    with pytest.raises(ValueError, match="cannot load target model_file"):
        T.add_target(MultibodyPlant(0.0), model_file=tmp_path / "none.sdf")


def test_the_robot_check_takes_the_target_only_when_named():
    """A second free body is not the robot's unless named in other_free_bodies: the paper's
    plant (no target) is checked as before."""
    with pytest.raises(P.ModelError, match="not the model's one free body"):
        P.make_satellite_plant(before_finalize=T.add_target)
    plant = P.make_satellite_plant(before_finalize=T.add_target, other_free_bodies=["target"])
    assert plant.time_step() == 0.0
    with pytest.raises(P.ModelError, match="other_free_bodies names 'link1'"):
        P.make_satellite_plant(other_free_bodies=["link1"])


# --- The prediction -------------------------------------------------------------------------


def test_the_prediction_follows_drakes_simulated_tumble_for_20_s():
    """Drake integrates the free body (continuous plant, RK3 at 1e-12); the predictor integrates
    Euler's equations from the pose and twist at t = 0. The grapple frame's pose, twist and
    acceleration agree to 1e-9 after 20 s of a tumble that nutates (ω in the body changes by
    order itself, so a constant-rate prediction would be off by metres)."""
    plant = _target_alone()
    context = plant.CreateDefaultContext()
    T.set_target_state(plant, context, **TUMBLE)
    body = plant.GetBodyByName("target")
    H = plant.GetFrameByName("handle")
    X_WT0 = plant.EvalBodyPoseInWorld(context, body)
    V_WT0 = plant.EvalBodySpatialVelocityInWorld(context, body)
    w_B0 = X_WT0.rotation().inverse() @ V_WT0.rotational()
    simulator = Simulator(plant, context)
    ApplySimulatorConfig(ACCURATE, simulator)
    model = T.RigidBodyModel.from_plant(plant)
    times = [5.0, 20.0]
    predicted = T.predict_grapple(model, X_WT0, V_WT0, times)
    for t, motion in zip(times, predicted, strict=True):
        simulator.AdvanceTo(t)
        X_WH = H.CalcPoseInWorld(context)
        V_WH = H.CalcSpatialVelocityInWorld(context)
        X_WT = plant.EvalBodyPoseInWorld(context, body)
        A_WT = plant.get_body_spatial_accelerations_output_port().Eval(context)[body.index()]
        A_WH = A_WT.Shift(X_WH.translation() - X_WT.translation(), V_WH.rotational())
        np.testing.assert_allclose(motion.X_WG.GetAsMatrix4(), X_WH.GetAsMatrix4(), atol=1e-9)
        np.testing.assert_allclose(motion.V_WG.get_coeffs(), V_WH.get_coeffs(), atol=1e-9)
        np.testing.assert_allclose(motion.A_WG.get_coeffs(), A_WH.get_coeffs(), atol=1e-9)
    w_B = X_WT.rotation().inverse() @ V_WH.rotational()
    assert np.linalg.norm(w_B - w_B0) > 0.3 * np.linalg.norm(w_B0)  # it nutates


def test_the_prediction_of_a_body_whose_origin_is_not_its_centre_of_mass():
    """A body built in Drake with its centre of mass off its origin, principal axes off its
    frame's and a grapple frame turned in it: the prediction from t = 0 matches Drake's
    simulation after 10 s (1e-9) and is the measurement itself at t = 0."""
    plant = MultibodyPlant(0.0)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    R_TP = RotationMatrix(RollPitchYaw(0.3, -0.2, 0.5))  # principal axes in T
    I_P = np.diag([0.5, 0.8, 1.1])
    I_T = R_TP.matrix() @ I_P @ R_TP.matrix().T
    body = plant.AddRigidBody(
        "target",
        SpatialInertia.MakeFromCentralInertia(
            12.0,
            [0.03, -0.02, 0.01],
            RotationalInertia(I_T[0, 0], I_T[1, 1], I_T[2, 2], I_T[0, 1], I_T[0, 2], I_T[1, 2]),
        ),
    )
    X_TG = RigidTransform(RollPitchYaw(0.1, 0.4, -0.7), [-0.3, 0.1, 0.05])
    G = plant.AddFrame(FixedOffsetFrame("handle", body.body_frame(), X_TG))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    T.set_target_state(plant, context, **TUMBLE)
    model = T.RigidBodyModel.from_plant(plant)
    X_WT0 = plant.EvalBodyPoseInWorld(context, body)
    V_WT0 = plant.EvalBodySpatialVelocityInWorld(context, body)
    start, end = T.predict_grapple(model, X_WT0, V_WT0, [0.0, 10.0])
    np.testing.assert_allclose(
        start.X_WG.GetAsMatrix4(), G.CalcPoseInWorld(context).GetAsMatrix4(), atol=1e-15
    )
    simulator = Simulator(plant, context)
    ApplySimulatorConfig(ACCURATE, simulator)
    simulator.AdvanceTo(10.0)
    np.testing.assert_allclose(
        end.X_WG.GetAsMatrix4(), G.CalcPoseInWorld(context).GetAsMatrix4(), atol=1e-9
    )
    np.testing.assert_allclose(
        end.V_WG.get_coeffs(), G.CalcSpatialVelocityInWorld(context).get_coeffs(), atol=1e-9
    )


def test_the_prediction_of_a_spin_about_a_principal_axis_is_the_closed_form():
    """A spin about the box's Z axis is steady: the grapple point circles the centre."""
    plant = _target_alone()
    model = T.RigidBodyModel.from_plant(plant)
    w, t = 0.4, 3.0
    (motion,) = T.predict_grapple(model, RigidTransform(), SpatialVelocity([0, 0, w], [0] * 3), [t])
    np.testing.assert_allclose(
        motion.X_WG.translation(), [-0.25 * np.cos(w * t), -0.25 * np.sin(w * t), 0], atol=1e-12
    )
    np.testing.assert_allclose(
        motion.A_WG.translational(), -(w**2) * motion.X_WG.translation(), atol=1e-12
    )


def test_the_predictor_system_extrapolates_from_its_latched_measurement():
    """Diagram: the object's plant -> sensor (zero noise) -> predictor latching every 0.5 s.
    Between latches its outputs are the plant's grapple frame (1e-9); latched values come from
    the measurement, so a predictor fed a wrong state would be off."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(_target_alone())
    sensor = builder.AddSystem(
        T.make_target_sensor(
            position_noise=0.0, attitude_noise=0.0, angular_velocity_noise=0.0, velocity_noise=0.0
        )
    )
    predictor = builder.AddSystem(
        T.TargetPredictor(model=T.RigidBodyModel.from_plant(plant), period=0.5)
    )
    builder.Connect(plant.get_state_output_port(), sensor.get_input_port())
    builder.Connect(sensor.GetOutputPort("noisy_signal"), predictor.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(ACCURATE, simulator)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    T.set_target_state(plant, plant_context, **TUMBLE)
    simulator.AdvanceTo(1.4)  # latched at 1.0, predicting 0.4 s ahead
    predictor_context = predictor.GetMyContextFromRoot(context)
    H = plant.GetFrameByName("handle")
    X_WG = predictor.GetOutputPort("grapple_pose").Eval(predictor_context)
    V_WG = predictor.GetOutputPort("grapple_twist").Eval(predictor_context)
    np.testing.assert_allclose(
        X_WG.GetAsMatrix4(), H.CalcPoseInWorld(plant_context).GetAsMatrix4(), atol=1e-9
    )
    np.testing.assert_allclose(
        V_WG.get_coeffs(), H.CalcSpatialVelocityInWorld(plant_context).get_coeffs(), atol=1e-9
    )
    A_WG = predictor.GetOutputPort("grapple_acceleration").Eval(predictor_context)
    body = plant.GetBodyByName("target")
    A_WT = plant.get_body_spatial_accelerations_output_port().Eval(plant_context)[body.index()]
    p_TH_W = X_WG.translation() - plant.EvalBodyPoseInWorld(plant_context, body).translation()
    A_WH = A_WT.Shift(p_TH_W, V_WG.rotational())
    np.testing.assert_allclose(A_WG.get_coeffs(), A_WH.get_coeffs(), atol=1e-9)
    assert predictor_context.get_discrete_state(0).value()[0] == 1.0


def _latched_predictor(period: float, angular_velocity):
    """A TargetPredictor alone, its input fixed at TUMBLE's pose and ``angular_velocity``,
    initialised (latched at t = 0); with that pose and twist for the reference."""
    model = T.RigidBodyModel.from_plant(_target_alone())
    X_WT = RigidTransform(RollPitchYaw(TUMBLE["rpy"]), TUMBLE["position"])
    V_WT = SpatialVelocity(np.asarray(angular_velocity), np.asarray(TUMBLE["velocity"]))
    predictor = T.TargetPredictor(model=model, period=period)
    context = predictor.CreateDefaultContext()
    q = X_WT.rotation().ToQuaternion()
    predictor.get_input_port().FixValue(
        context, [q.w(), q.x(), q.y(), q.z(), *X_WT.translation(), *angular_velocity,
                  *TUMBLE["velocity"]]
    )  # fmt: skip
    Simulator(predictor, context).Initialize()
    return predictor, context, model, X_WT, V_WT


#: The predictor's reading of its one integration per latch against an integration of its own
#: up to each time (predict_grapple): both DOP853 at rtol 1e-13 on values of ~2 m (measured
#: at most 3.3e-14 over a 1 s latch of the fast tumble), so 1e-12.
FAST_PATH_TOLERANCE = 1e-12


@pytest.mark.parametrize("period", [0.1, 1.0])
@pytest.mark.parametrize("angular_velocity", [[0.3, 0.2, 0.5], [0.0, 0.0, np.radians(10)]])
def test_the_predictors_one_integration_per_latch_is_predict_grapple_at_every_time(
    period, angular_velocity
):
    """Every time in a latch's period (the next latch's time included): the predictor's pose,
    twist and acceleration, read from the latch's dense output, against ``predict_grapple``
    integrating from the same measurement to that time alone."""
    predictor, context, model, X_WT, V_WT = _latched_predictor(period, angular_velocity)
    for tau in np.linspace(0.0, period, 23):
        context.SetTime(tau)
        (reference,) = T.predict_grapple(model, X_WT, V_WT, [tau])
        X_WG = predictor.GetOutputPort("grapple_pose").Eval(context)
        V_WG = predictor.GetOutputPort("grapple_twist").Eval(context)
        A_WG = predictor.GetOutputPort("grapple_acceleration").Eval(context)
        np.testing.assert_allclose(
            X_WG.GetAsMatrix4(), reference.X_WG.GetAsMatrix4(), rtol=0, atol=FAST_PATH_TOLERANCE
        )
        for got, want in ((V_WG, reference.V_WG), (A_WG, reference.A_WG)):
            np.testing.assert_allclose(
                got.get_coeffs(), want.get_coeffs(), rtol=0, atol=FAST_PATH_TOLERANCE
            )


def test_the_predictor_integrates_once_per_latch(monkeypatch):
    """Over 0.35 s at 1 ms ticks with a 0.1 s latch: four latches (0, 0.1, 0.2, 0.3 s), four
    integrations, however many times the outputs are read; past the horizon (a latch missed,
    driven by hand) it integrates from the latch again and still gives predict_grapple."""
    predictor, context, model, X_WT, V_WT = _latched_predictor(0.1, [0.3, 0.2, 0.5])
    calls = []
    real = T.solve_ivp
    monkeypatch.setattr(T, "solve_ivp", lambda *a, **k: calls.append(1) or real(*a, **k))
    simulator = Simulator(predictor, context)
    simulator.Initialize()  # latches again at t = 0: one integration
    for k in range(351):
        simulator.AdvanceTo(k * 1e-3)
        predictor.GetOutputPort("grapple_pose").Eval(context)
        predictor.GetOutputPort("grapple_acceleration").Eval(context)
    assert len(calls) == 4
    context.SetTime(context.get_time() + 0.5)  # 0.55 s after the last latch, at 0.3 s
    X_WG = predictor.GetOutputPort("grapple_pose").Eval(context)
    # The input never changed: the latch at 0.3 s holds the same state, 0.55 s before.
    (reference,) = T.predict_grapple(model, X_WT, V_WT, [0.55])
    assert len(calls) == 6  # the fallback's integration and the reference's
    np.testing.assert_allclose(
        X_WG.GetAsMatrix4(), reference.X_WG.GetAsMatrix4(), atol=FAST_PATH_TOLERANCE
    )


def test_the_target_sensor_noise_has_its_stated_levels():
    """2000 seeded draws of the sensor on a constant state: each channel's standard deviation
    within 10 % of its σ (the sample σ's error is ~1.6 %), mean near 0, and the attitude error
    of the normalised quaternion (rotation vector of R_true^T R_meas) has σ ≈ attitude_noise
    per axis, as the sensor's docstring claims."""
    levels = dict(
        position_noise=2e-3, attitude_noise=4e-3, angular_velocity_noise=1e-3, velocity_noise=5e-4
    )
    builder = DiagramBuilder()
    q_WT = RotationMatrix.MakeXRotation(0.4).ToQuaternion().wxyz()
    x = np.concatenate([q_WT, [1, 2, 3], [0.1, 0.2, 0.3], [0.01, 0.02, 0.03]])
    source = builder.AddSystem(ConstantVectorSource(x))
    sensor = builder.AddSystem(T.make_target_sensor(sample_period=0.01, **levels))
    builder.Connect(source.get_output_port(), sensor.get_input_port())
    log = LogVectorOutput(sensor.GetOutputPort("noisy_signal"), builder, publish_period=0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    diagram.SetRandomContext(simulator.get_mutable_context(), RandomGenerator(31))
    simulator.AdvanceTo(20.0 - 1e-9)
    measured = log.FindLog(simulator.get_context()).data().T
    assert len(measured) == 2000
    noise = measured - x
    sigmas = np.array(
        [levels["attitude_noise"] / 2] * 4
        + [levels["position_noise"]] * 3
        + [levels["angular_velocity_noise"]] * 3
        + [levels["velocity_noise"]] * 3
    )
    np.testing.assert_allclose(noise.std(axis=0), sigmas, rtol=0.1)
    assert np.all(np.abs(noise.mean(axis=0)) < 0.15 * sigmas)
    R_true = RotationMatrix.MakeXRotation(0.4)
    angles = []
    for row in measured:
        X_WT, _ = T.pose_and_twist_from_state(row)
        aa = (R_true.inverse() @ X_WT.rotation()).ToAngleAxis()
        angles.append(aa.angle() * aa.axis())
    np.testing.assert_allclose(np.std(angles, axis=0), levels["attitude_noise"], rtol=0.1)


# --- The grasp ------------------------------------------------------------------------------


JOINTS_Q = [0.3, 0.6, -0.4]
JOINTS_V = [0.05, -0.03, 0.04]


def _capture_at_the_handle(*, time_step=1e-3, gap=0.0, approach=0.0, joints_v=JOINTS_V):
    """The robot and the target, the handle's frame H on the end effector's E (offset by
    ``gap`` along E's x, the approach direction) moving with E's twist (plus ``approach``
    [m/s] towards E along its x)."""
    builder = DiagramBuilder()
    capture = C.add_capture_plant(builder, time_step=time_step)
    plant = capture.plant
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    q, v = plant.GetPositions(context), plant.GetVelocities(context)
    q[P.joint_position_indices(plant)] = JOINTS_Q
    v[P.joint_velocity_indices(plant)] = joints_v
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    E, H = capture.grasp.end_effector, capture.grasp.grapple
    X_WE, V_WE = E.CalcPoseInWorld(context), E.CalcSpatialVelocityInWorld(context)
    X_WT = X_WE @ RigidTransform([gap, 0, 0]) @ H.GetFixedPoseInBodyFrame().inverse()
    w = V_WE.rotational()
    v_WT = V_WE.translational() + np.cross(w, X_WT.translation() - X_WE.translation())
    v_WT -= approach * X_WE.rotation().col(0)
    plant.SetFreeBodyPose(context, capture.target_body, X_WT)
    plant.SetFreeBodySpatialVelocity(context, capture.target_body, SpatialVelocity(w, v_WT))
    return capture, simulator, context


def _target_own_angular_momentum(capture, context):
    plant = capture.plant
    p = plant.CalcCenterOfMassPositionInWorld(context, [capture.target_instance])
    return plant.CalcSpatialMomentumInWorldAboutPoint(context, [capture.target_instance], p)


def test_momentum_is_conserved_through_a_matched_grasp():
    """Handle and end effector coincide with matched twists; the weld is on from t = 0 for 1 s
    at 1 ms. The stack's spatial momentum about its centre of mass changes by < 2e-6 of itself
    (measured 3.0e-7; the same plant with the weld off drifts 8e-8: the discrete scheme's own
    error; the rest is SAP's, whose solver stops at a relative tolerance of 1e-6), and the
    weld holds H on E to 1e-8 m and 1e-5 m/s, axes to 1e-8 rad (measured 6e-9 m, 3e-6 m/s,
    8e-10 rad)."""
    capture, simulator, context = _capture_at_the_handle()
    plant = capture.plant
    assert capture.grasp.is_active(context)  # Drake's default: active
    assert capture.grasp.errors(context) == pytest.approx((0, 0), abs=1e-15)
    _, L0 = P.com_and_momentum(plant, context)
    simulator.AdvanceTo(1.0)
    _, L1 = P.com_and_momentum(plant, context)
    assert np.abs(L1 - L0).max() < 2e-6 * np.abs(L0).max()
    position_error, velocity_error = capture.grasp.errors(context)
    assert position_error < 1e-8 and velocity_error < 1e-5
    R_EH = capture.grasp.grapple.CalcPose(context, capture.grasp.end_effector).rotation()
    assert R_EH.ToAngleAxis().angle() < 1e-8
    assert np.linalg.norm(L0[:3]) > 1.0


def test_a_weld_across_a_gap_makes_momentum():
    """The issue's warning: a weld switched on across a 5 mm gap at a 1 ms step closes it
    (halving it every step: 2.5 mm after one) and changes the stack's angular momentum by
    ~4e-4 of the object's own angular momentum (measured 3.7e-4; matched: 4e-7); at a 10×
    finer step it is 10× larger (measured 3.8e-3): the effect grows as gap / step."""
    changes = {}
    for time_step, gap in ((1e-3, 0.0), (1e-3, 5e-3), (1e-4, 5e-3)):
        capture, simulator, context = _capture_at_the_handle(time_step=time_step, gap=gap)
        plant = capture.plant
        H_target = np.linalg.norm(_target_own_angular_momentum(capture, context).rotational())
        _, L0 = P.com_and_momentum(plant, context)
        simulator.AdvanceTo(time_step)
        assert capture.grasp.errors(context)[0] == pytest.approx(gap / 2, rel=0.05, abs=1e-8)
        simulator.AdvanceTo(0.02)
        _, L1 = P.com_and_momentum(plant, context)
        changes[time_step, gap] = np.linalg.norm(L1[:3] - L0[:3]) / H_target
        assert capture.grasp.errors(context)[0] < 1e-8  # closed
    assert changes[1e-3, 0.0] < 2e-6
    assert 2e-4 < changes[1e-3, 5e-3] < 8e-4
    assert 5 < changes[1e-4, 5e-3] / changes[1e-3, 5e-3] < 20


def test_run_with_grasp_switches_the_weld_on_when_the_handle_is_within_tolerance():
    """Robot at rest, the handle 1 cm from the end effector, closing at 3 mm/s with no spin:
    nothing touches, so the gap shrinks linearly and is first <= 5 mm at the first step past
    5 mm / 3 mm/s = 1.6667 s. The weld is then on and holds."""
    capture, simulator, context = _capture_at_the_handle(
        gap=0.01, approach=0.003, joints_v=[0, 0, 0]
    )
    grasp = capture.grasp
    grasp.activate(context, False)
    t_grasp = C.run_with_grasp(simulator, grasp, end_time=2.0)
    expected = np.ceil(0.005 / 0.003 / 1e-3 - 1e-9) * 1e-3
    assert t_grasp == pytest.approx(expected, abs=1e-9)
    assert grasp.is_active(context) and context.get_time() == 2.0
    assert grasp.errors(context)[0] < 1e-6


def test_run_with_grasp_returns_none_when_the_handle_never_comes():
    capture, simulator, context = _capture_at_the_handle(gap=0.05, joints_v=[0, 0, 0])
    capture.grasp.activate(context, False)
    assert C.run_with_grasp(simulator, capture.grasp, end_time=0.1) is None
    assert not capture.grasp.is_active(context)
    with pytest.raises(ValueError, match=r"^end_time = 0.05; expected a finite time >= now"):
        C.run_with_grasp(simulator, capture.grasp, end_time=0.05)


def test_a_measured_state_is_normalised_or_rejected():
    x = np.concatenate([[2.0, 0, 0, 0], [1, 2, 3], [0.1, 0.2, 0.3], [4, 5, 6]])
    X_WT, V_WT = T.pose_and_twist_from_state(x)
    np.testing.assert_allclose(X_WT.rotation().matrix(), np.eye(3), atol=1e-15)
    np.testing.assert_array_equal(V_WT.get_coeffs(), x[7:])
    for bad in (np.zeros(13), x[:12], np.full(13, np.nan)):
        with pytest.raises(ValueError, match="expected 13 finite numbers"):
            T.pose_and_twist_from_state(bad)


def test_the_target_sensor_names_a_bad_level():
    with pytest.raises(ValueError, match=r"^attitude_noise = -0.1; expected a finite"):
        T.make_target_sensor(attitude_noise=-0.1)
    with pytest.raises(ValueError, match=r"^velocity_noise = nan; expected"):
        T.make_target_sensor(velocity_noise=float("nan"))


def test_the_grasp_wrench_is_the_momentum_the_weld_moves_between_robot_and_target():
    """net_spatial_force_on(target) while held, against the momentum change over one step of
    the target (1e-6 of it) and, with the sign flipped, of the robot (the weld's reaction, to
    the discrete scheme's momentum drift in a step, measured 2e-4 of it)."""
    capture, simulator, context = _capture_at_the_handle()
    plant = capture.plant
    robot = [plant.GetModelInstanceByName("ffsat_3r")]
    simulator.AdvanceTo(0.1)
    p = plant.CalcCenterOfMassPositionInWorld(context, [capture.target_instance])
    before = [
        plant.CalcSpatialMomentumInWorldAboutPoint(context, instances, p).get_coeffs()
        for instances in ([capture.target_instance], robot)
    ]
    simulator.AdvanceTo(0.101)
    wrench = C.net_spatial_force_on(plant, context, capture.target_body)
    after = [
        plant.CalcSpatialMomentumInWorldAboutPoint(context, instances, p).get_coeffs()
        for instances in ([capture.target_instance], robot)
    ]
    target_rate, robot_rate = [(a - b) / 1e-3 for a, b in zip(after, before, strict=True)]
    # Force: exact up to rounding. Torque about the moved COM: the shift is O(h).
    assert np.linalg.norm(wrench[3:]) > 1e-3
    np.testing.assert_allclose(wrench[3:], target_rate[3:], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(wrench[3:], -robot_rate[3:], rtol=1e-3, atol=1e-7)
    np.testing.assert_allclose(wrench[:3], target_rate[:3], rtol=1e-2, atol=1e-6)
    contacts = plant.get_contact_results_output_port().Eval(context)
    assert contacts.num_point_pair_contacts() == 0  # the robot has no collision geometry


@pytest.mark.parametrize("contact", ["point", "hydroelastic"])
def test_contact_forces_are_read_in_world_from_the_contact_results(contact):
    """Two shipped boxes (the second turned about Z so the handles face away) meet face to
    face at 5 cm/s on the discrete SAP plant. contact_force_on, summed over the steps times h,
    is each box's momentum change (the sign and frame of Drake's contact results): point
    contact to rounding (measured 6e-15 N s), hydroelastic to 1e-5 (measured 3.3e-6 N s of
    0.55: its reported force is not quite the step's impulse / h); the pair's total momentum
    stays, and the struck box takes between half (plastic) and all (elastic) of the 1 kg m/s
    (measured 0.505 point, 0.551 hydroelastic)."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap"), builder
    )
    plant.set_contact_model(C.CONTACT_MODELS[contact])
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    first = T.add_target(plant)
    (second,) = Parser(plant, "second").AddModels(str(T.default_target_file()))
    plant.Finalize()
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    A, B = (plant.GetBodyByName("target", instance) for instance in (first, second))
    plant.SetFreeBodySpatialVelocity(context, A, SpatialVelocity([0, 0, 0], [0.05, 0, 0]))
    plant.SetFreeBodyPose(
        context, B, RigidTransform(RotationMatrix.MakeZRotation(np.pi), [0.41, 0.02, 0.01])
    )

    def momenta():
        return [
            plant.CalcSpatialMomentumInWorldAboutPoint(context, [i], [0, 0, 0]).translational()
            for i in (first, second)
        ]

    before = momenta()
    impulses = np.zeros((2, 3))
    for k in range(1, 601):
        simulator.AdvanceTo(k * 1e-3)
        impulses += 1e-3 * np.array([C.contact_force_on(plant, context, body) for body in (A, B)])
    after = momenta()
    for impulse, p0, p1 in zip(impulses, before, after, strict=True):
        np.testing.assert_allclose(
            impulse, p1 - p0, atol={"point": 1e-12, "hydroelastic": 1e-5}[contact]
        )
    np.testing.assert_allclose(sum(after), sum(before), atol=1e-9)
    assert 0.5 - 1e-3 < impulses[1][0] < 1.0 + 1e-3


def test_the_step_changes_the_held_motion_by_little():
    """The same matched grasp at 1 ms and 0.1 ms for 0.5 s: the target's position differs by
    < 1e-5 m (measured 4.7e-8; twists 1.3e-6), against a 5.4 cm motion."""
    positions = []
    for time_step in (1e-3, 1e-4):
        capture, simulator, context = _capture_at_the_handle(time_step=time_step)
        start = capture.plant.EvalBodyPoseInWorld(context, capture.target_body).translation()
        simulator.AdvanceTo(0.5)
        positions.append(
            capture.plant.EvalBodyPoseInWorld(context, capture.target_body).translation()
        )
    assert np.linalg.norm(positions[1] - start) > 0.01
    assert np.linalg.norm(positions[0] - positions[1]) < 1e-5


def test_the_base_helpers_find_the_robots_base_beside_the_target():
    """With the target in the plant (a second free body), the base is still the robot's: its
    velocity indices pick the base's twist, not the target's."""
    capture, _, context = _capture_at_the_handle()
    plant = capture.plant
    assert P.base_body_of(plant).name() == "base"
    v = plant.GetVelocities(context)
    v[P.base_velocity_indices(plant)] = [0.01, 0.02, 0.03, 0.1, 0.2, 0.3]
    plant.SetVelocities(context, v)
    V_WB = plant.EvalBodySpatialVelocityInWorld(context, plant.GetBodyByName("base"))
    np.testing.assert_array_equal(V_WB.get_coeffs(), [0.01, 0.02, 0.03, 0.1, 0.2, 0.3])


def test_the_paper_plant_stays_continuous():
    plant = P.make_satellite_plant()
    assert plant.time_step() == 0.0 and plant.num_constraints() == 0
    assert not plant.HasBodyNamed("target")


def test_the_capture_plant_is_discrete_sap_with_the_contact_model_asked_for():
    for contact, model in (
        ("point", ContactModel.kPoint),
        ("hydroelastic", ContactModel.kHydroelasticWithFallback),
    ):
        capture = C.add_capture_plant(DiagramBuilder(), contact=contact, time_step=2e-3)
        plant = capture.plant
        assert plant.get_contact_model() == model and plant.time_step() == 2e-3
        assert plant.get_discrete_contact_approximation() == DiscreteContactApproximation.kSap
        assert plant.num_constraints() == 1
        assert plant.gravity_field().gravity_vector().tolist() == [0, 0, 0]


def test_add_capture_plant_rejects_bad_settings_in_one_line():
    for kwargs, message in (
        ({"contact": "soft"}, r"^contact = 'soft'; expected one of \['hydroelastic', 'point'\]$"),
        ({"time_step": 0.0}, r"^time_step = 0.0; expected a finite number > 0$"),
        ({"position_tolerance": -1}, r"^position_tolerance = -1; expected"),
    ):
        with pytest.raises(ValueError, match=message):
            C.add_capture_plant(DiagramBuilder(), **kwargs)


# --- Detumbling -----------------------------------------------------------------------------


def _relative_angular_velocity(plant, context, target):
    """|ω_WT - ω_WB|: the object's rotation relative to the base."""
    w_WB = plant.EvalBodySpatialVelocityInWorld(context, plant.GetBodyByName("base"))
    w_WT = plant.EvalBodySpatialVelocityInWorld(context, target)
    return np.linalg.norm(w_WT.rotational() - w_WB.rotational())


def test_the_arm_stops_the_held_object_and_the_stack_turns_as_one_body():
    """Held (matched weld), the arm's joints driven by a PD to their grasp angles (Drake's
    PidController: an internal torque): the joint rates, i.e. the object's motion relative to
    the base, and the object's angular velocity relative to the base decay by 100× in 6 s,
    the stack still turns, and its angular momentum about its COM stays (< 2e-5 of itself;
    measured: rates 0.27 -> 1.9e-5 rad/s, relative ω 0.11 -> 1.9e-5 rad/s, momentum 6e-6)."""
    builder = DiagramBuilder()
    capture = C.add_capture_plant(builder)
    plant = capture.plant
    n = plant.num_multibody_states()
    rows = P.joint_state_indices(plant)
    projection = np.zeros((len(rows), n))
    projection[np.arange(len(rows)), rows] = 1
    pid = builder.AddSystem(PidController(projection, [100.0] * 3, [0.0] * 3, [300.0] * 3))
    desired = builder.AddSystem(ConstantVectorSource(np.concatenate([JOINTS_Q, [0, 0, 0]])))
    builder.Connect(plant.get_state_output_port(), pid.get_input_port_estimated_state())
    builder.Connect(desired.get_output_port(), pid.get_input_port_desired_state())
    builder.Connect(pid.get_output_port_control(), plant.get_actuation_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    q, v = plant.GetPositions(context), plant.GetVelocities(context)
    q[P.joint_position_indices(plant)] = JOINTS_Q
    v[P.joint_velocity_indices(plant)] = [0.2, -0.15, 0.1]
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    E, H = capture.grasp.end_effector, capture.grasp.grapple
    X_WE, V_WE = E.CalcPoseInWorld(context), E.CalcSpatialVelocityInWorld(context)
    X_WT = X_WE @ H.GetFixedPoseInBodyFrame().inverse()
    V_WT = V_WE.Shift(X_WT.translation() - X_WE.translation())
    plant.SetFreeBodyPose(context, capture.target_body, X_WT)
    plant.SetFreeBodySpatialVelocity(context, capture.target_body, V_WT)
    _, L0 = P.com_and_momentum(plant, context)
    rates0 = np.linalg.norm(plant.GetVelocities(context)[P.joint_velocity_indices(plant)])
    relative0 = _relative_angular_velocity(plant, context, capture.target_body)
    simulator.AdvanceTo(6.0)
    _, L1 = P.com_and_momentum(plant, context)
    rates1 = np.linalg.norm(plant.GetVelocities(context)[P.joint_velocity_indices(plant)])
    assert rates1 < rates0 / 100
    relative1 = _relative_angular_velocity(plant, context, capture.target_body)
    assert relative1 < relative0 / 100
    w_base = plant.EvalBodySpatialVelocityInWorld(context, plant.GetBodyByName("base"))
    assert np.linalg.norm(w_base.rotational()) > 1e-2  # still turning
    np.testing.assert_allclose(L1, L0, atol=2e-5 * np.abs(L0).max())


def test_seeding_switches_the_weld_back_on():
    """The weld's status is a plant parameter: SetRandomContext resets it to Drake's default
    (active), so a run switches it off after seeding, as add_capture_plant says."""
    builder = DiagramBuilder()
    capture = C.add_capture_plant(builder)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = capture.plant.GetMyMutableContextFromRoot(context)
    capture.grasp.activate(plant_context, False)
    assert not capture.grasp.is_active(plant_context)
    diagram.SetRandomContext(context, RandomGenerator(3))
    assert capture.grasp.is_active(plant_context)
