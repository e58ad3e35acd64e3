"""The satellite plant: structure, free-floating physics (eq. 27), model loading errors, and the
model found from an installed wheel."""

import os
import subprocess
import sys
import textwrap
import venv
from pathlib import Path

import numpy as np
import paper_reference
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Sine

from ffsat_drake import plant as P

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def plant():
    return P.make_satellite_plant()


def test_structure(plant):
    assert plant.num_velocities() == 9
    assert plant.num_positions() == 10  # quaternion floating base: nq != nv
    assert plant.num_actuators() == 3
    assert plant.is_finalized() and plant.time_step() == 0.0
    np.testing.assert_array_equal(plant.gravity_field().gravity_vector(), np.zeros(3))
    base = plant.GetBodyByName("base")
    assert base.is_floating_base_body()
    assert plant.GetFloatingBaseBodies() == {base.index()}
    for name in ("link1", "link2", "link3"):
        assert not plant.GetBodyByName(name).is_floating_base_body()
    actuated = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()]
    assert actuated == ["joint1", "joint2", "joint3"]
    B = plant.MakeActuationMatrix()
    np.testing.assert_array_equal(B[P.joint_velocity_indices(plant)], np.eye(3))
    assert np.count_nonzero(B) == 3
    assert P.end_effector_frame(plant).body().name() == "link3"
    for name in ("joint1", "joint2", "joint3"):
        joint = plant.GetJointByName(name)
        assert joint.type_name() == "revolute"
        assert joint.default_damping() == 0.0
        assert np.all(np.isinf(joint.position_upper_limits()))
    for i in plant.GetJointActuatorIndices():
        assert np.isinf(plant.get_joint_actuator(i).effort_limit())


def test_state_indices_match_names(plant):
    q_names = plant.GetPositionNames(add_model_instance_prefix=False)
    v_names = plant.GetVelocityNames(add_model_instance_prefix=False)
    x_names = q_names + v_names
    names = [x_names[i] for i in P.joint_state_indices(plant)]
    assert names == [f"joint{i}_q" for i in (1, 2, 3)] + [f"joint{i}_w" for i in (1, 2, 3)]


def test_inertia_matches_table_2(plant):
    """Re-types Table 2 and eqs. (13)-(14) to check the SDFormat file against the paper."""
    context = plant.CreateDefaultContext()
    base = plant.GetBodyByName("base")
    assert base.get_mass(context) == 35.0
    I_base = base.CalcSpatialInertiaInBodyFrame(context).CalcRotationalInertia()
    np.testing.assert_allclose(
        I_base.CopyToFullMatrix3(), np.eye(3) * 35 * (0.5**2 + 0.5**2) / 12, rtol=1e-15
    )
    for name in ("link1", "link2", "link3"):
        M_LLo = plant.GetBodyByName(name).CalcSpatialInertiaInBodyFrame(context)
        assert M_LLo.get_mass() == 1.0
        np.testing.assert_allclose(M_LLo.get_com(), [0.5, 0, 0], rtol=1e-14, atol=1e-15)
        # About the proximal end (the body origin): 0 along the rod, m l^2 / 3 across it.
        np.testing.assert_allclose(
            M_LLo.CalcRotationalInertia().CopyToFullMatrix3(),
            np.diag([0, 1 / 3, 1 / 3]),
            rtol=0,
            atol=1e-15,
        )


def test_euler_xyz_convention():
    """R = Rot(X, α) Rot(Y, β) Rot(Z, γ), built here from elementary rotations."""

    def rot(axis, t):
        c, s = np.cos(t), np.sin(t)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        R = np.eye(3)
        R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
        return R

    rng = np.random.default_rng(1)
    for _ in range(100):
        angles = rng.uniform([-np.pi, -np.pi / 2 + 0.01, -np.pi], [np.pi, np.pi / 2 - 0.01, np.pi])
        R = rot(0, angles[0]) @ rot(1, angles[1]) @ rot(2, angles[2])
        np.testing.assert_allclose(P.euler_xyz(R), angles, rtol=0, atol=5e-14)


def _simulate_free_flight(duration):
    builder = DiagramBuilder()
    plant, _ = P.add_satellite(builder)
    torques = builder.AddSystem(
        Sine(amplitudes=[0.3, -0.2, 0.25], frequencies=[0.7, 1.1, 1.9], phases=[0.5, 1.0, 0.0])
    )
    builder.Connect(torques.get_output_port(0), plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    # RK3 at accuracy 1e-10: at 1e-8 the momentum drifts to ~5e-9 over 10 s, above the bound.
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-10), simulator
    )
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    q = plant.GetPositions(context)
    q[P.joint_position_indices(plant)] = [0.6, -1.0, -0.3]
    plant.SetPositions(context, q)
    start = (*P.com_and_momentum(plant, context), P.base_euler_xyz(plant, context))
    p_WB0 = plant.GetFreeBodyPose(context, plant.GetBodyByName("base")).translation()
    simulator.AdvanceTo(duration)
    p_WB = plant.GetFreeBodyPose(context, plant.GetBodyByName("base")).translation()
    end = (*P.com_and_momentum(plant, context), P.base_euler_xyz(plant, context))
    return start, end, p_WB - p_WB0


def test_free_floating_conserves_com_and_momentum():
    """From rest, with joint torques and no external force, the base moves but the system centre
    of mass stays put and the spatial momentum stays zero (eq. 27)."""
    (com0, h0, euler0), (com, h, euler), dp_WB = _simulate_free_flight(10.0)
    np.testing.assert_array_equal(h0, np.zeros(6))
    assert np.linalg.norm(dp_WB) > 0.05  # the base translates ...
    assert np.linalg.norm(euler - euler0) > 0.5  # ... and rotates, by a clear margin
    assert np.linalg.norm(com - com0) <= 5e-11  # measured 2.9e-12
    assert np.abs(h).max() <= 1e-9


def test_missing_model_file(tmp_path):
    path = tmp_path / "nope.sdf"
    with pytest.raises(P.ModelError, match=r"nope\.sdf.*does not exist"):
        P.make_satellite_plant(model_file=path)


def test_malformed_model_file(tmp_path):
    path = tmp_path / "broken.sdf"
    path.write_text("<sdf version='1.9'><model name='x'><link name='base'>")
    with pytest.raises(P.ModelError, match=r"cannot parse model file .*broken\.sdf"):
        P.make_satellite_plant(model_file=path)


def test_model_file_without_the_arm(tmp_path):
    """A model of a base alone is refused, naming what is missing: the end-effector frame the
    task needs, or (with no frame asked for) any actuated joint."""
    path = tmp_path / "box.sdf"
    path.write_text(
        "<?xml version='1.0'?><sdf version='1.9'><model name='box'>"
        "<link name='base'><inertial><mass>1</mass></inertial></link></model></sdf>"
    )
    with pytest.raises(P.ModelError, match=r"box\.sdf' has no actuated joint$"):
        P.make_satellite_plant(model_file=path, frames=())
    with pytest.raises(
        P.ModelError, match=r"box\.sdf' has no frame 'end_effector'; its frames: base, world$"
    ):
        P.make_satellite_plant(model_file=path)


def test_discrete_time_step():
    assert P.make_satellite_plant(time_step=1e-3).time_step() == 1e-3


def test_check_plant(plant):
    assert P.check_plant(plant) is plant
    with pytest.raises(ValueError, match=r"plant = None; expected a MultibodyPlant"):
        P.check_plant(None)
    with pytest.raises(ValueError, match="not finalised; call plant.Finalize"):
        P.check_plant(MultibodyPlant(0.0))


@pytest.mark.slow
def test_model_found_from_installed_wheel(tmp_path):
    """A regular (non-editable) wheel ships models/ and loads the plant from it."""
    wheel_dir = tmp_path / "wheel"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", wheel_dir, REPO],
        check=True,
    )
    (wheel,) = wheel_dir.glob("ffsat_drake-*.whl")
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    subprocess.run(
        [python, "-m", "pip", "install", "--no-deps", "--no-index", "-q", wheel], check=True
    )
    # Drake and numpy come from this environment, appended after the new venv's own packages, so
    # ffsat_drake resolves to the wheel (an editable install's own path hook is not processed).
    site = Path(np.__file__).resolve().parent.parent
    (next((env_dir / "lib").glob("python*/site-packages")) / "parent.pth").write_text(f"{site}\n")
    script = textwrap.dedent(
        """
        import ffsat_drake, ffsat_drake.plant as P
        plant = P.make_satellite_plant()
        print(ffsat_drake.__file__)
        print(P.default_model_file())
        print(plant.num_velocities())
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [python, "-c", script], cwd=tmp_path, env=env, check=True, capture_output=True, text=True
    ).stdout.split()
    assert out[0].startswith(str(env_dir))
    assert out[1] == str(Path(out[0]).parent / "models" / "ffsat_3r.sdf")
    assert out[2] == "9"


def _random_state(plant, context, rng):
    """A random floating-base state: unit quaternion, position, velocities, joint state."""
    quaternion = rng.normal(size=4)
    q = np.concatenate(
        [
            quaternion / np.linalg.norm(quaternion),
            rng.uniform(-2, 2, 3),
            rng.uniform(-np.pi, np.pi, 3),
        ]
    )
    plant.SetPositions(context, q)
    plant.SetVelocities(context, rng.uniform(-1, 1, plant.num_velocities()))


def _to_paper(plant, context):
    """The Drake state in the paper's generalised coordinates (eq. 6), via the reference."""
    X_WB = plant.GetFreeBodyPose(context, plant.GetBodyByName("base"))
    V_WB = plant.EvalBodySpatialVelocityInWorld(context, plant.GetBodyByName("base"))
    return paper_reference.paper_coordinates(
        X_WB.translation(),
        X_WB.rotation().matrix(),
        V_WB.rotational(),
        V_WB.translational(),
        plant.GetPositions(context)[P.joint_position_indices(plant)],
        plant.GetVelocities(context)[P.joint_velocity_indices(plant)],
    )


def test_matches_the_papers_model(plant):
    """At 100 random states, Drake's end-effector position, kinetic energy, centre of mass and
    momentum equal the paper's model (eqs. 1-5, 13-17) computed independently in numpy."""
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(2)
    frame_E = P.end_effector_frame(plant)
    for _ in range(100):
        _random_state(plant, context, rng)
        q, qdot = _to_paper(plant, context)
        # 5e-14 m: positions are O(1) m built from a dozen products; round-off is ~1e-15
        # (measured 1.3e-15).
        np.testing.assert_allclose(
            frame_E.CalcPoseInWorld(context).translation(),
            paper_reference.end_effector_position(q),
            rtol=0,
            atol=5e-14,
        )
        # 2e-14 relative: the energies are sums of O(1..100) terms (measured 9e-16).
        np.testing.assert_allclose(
            plant.CalcKineticEnergy(context),
            paper_reference.kinetic_energy(q, qdot),
            rtol=2e-14,
        )
        p_WScm, h = P.com_and_momentum(plant, context)
        np.testing.assert_allclose(p_WScm, paper_reference.center_of_mass(q), rtol=0, atol=1e-14)
        np.testing.assert_allclose(
            h[3:], paper_reference.linear_momentum(q, qdot), rtol=0, atol=2e-13
        )
        np.testing.assert_allclose(
            h[:3], paper_reference.angular_momentum_about_com(q, qdot), rtol=0, atol=1e-12
        )


def test_mass_matrix_matches_the_papers_energy(plant):
    """Drake's M (in v) and the paper's M (in q̇, eq. 17) give the same kinetic energy
    ½ vᵀ M v = ½ q̇ᵀ M_paper q̇ for every velocity: checked on the 9 basis directions and pairs
    through the polarisation identity, at 20 random configurations."""
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    for _ in range(20):
        _random_state(plant, context, rng)
        M = plant.CalcMassMatrix(context)
        # Map v -> q̇ (paper) for each unit velocity direction: linear in v.
        T = np.empty((9, 9))
        for i in range(9):
            plant.SetVelocities(context, np.eye(9)[i])
            T[:, i] = _to_paper(plant, context)[1]
        q, _ = _to_paper(plant, context)
        np.testing.assert_allclose(T.T @ paper_reference.mass_matrix(q) @ T, M, rtol=0, atol=2e-13)
