"""Catching a tumbling object (ffsat_drake.target): the shipped target model, the torque-free
prediction of its grapple frame against Drake simulating the object alone, and the
measurement noise."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, ContactModel, MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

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
    assert predictor_context.get_discrete_state(0).value()[0] == 1.0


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
