"""Robot models written only for the tests: shapes that no shipped model file contains.

``planar_4r_prismatic_urdf()`` is a free-floating robot with more joints than task outputs and a
prismatic joint: n = 4 actuated joints (revolute, revolute, prismatic, revolute) against an
m = 3 position task, so the controller has a one-dimensional null space and must handle a joint
whose coordinate is a length [m], not an angle. The shipped models are the paper's 3R arm
(n = m = 3), the dual arm (n = m = 6) and the 7-DOF arm with a pose task (n = 7, m = 6): none has
a prismatic joint.

The numbers are made up for the tests (no source): round values of the same kind as the paper's
(section 2, Table 2): uniform thin rods (inertia m l^2 / 12 across the rod, centre of mass at
l / 2, zero about the rod's axis, as the paper's eq. 13) on a solid cuboid base.

    body  : free base, a solid 0.4 m cube of 20 kg, Ixx = Iyy = Izz = 20 (0.4^2 + 0.4^2) / 12
            = 0.5333 kg m^2, origin at its mass centre.
    j1    : revolute about body Z at (0.1, 0, 0.2) (top face)  -> link1, rod 1 kg, 0.5 m along +X.
    j2    : revolute about link1 Z at the tip of link1 (0.5, 0, 0) -> link2, rod 1 kg, 0.5 m.
    slide : prismatic along link2 X at the tip of link2 (0.5, 0, 0) -> link3, rod 0.5 kg, 0.3 m;
            slide = 0 puts link3's start at link2's tip, slide > 0 pushes it out along the rod.
    j4    : revolute about link3 +Y at the tip of link3 (0.3, 0, 0) -> link4, rod 0.5 kg, 0.4 m
            (j4 > 0 tips link4 down, towards -Z, out of the plane of j1 and j2: without it the
            tip could not move in Z and a 3D position task would be singular everywhere).
    tip   : massless frame at the end of link4 (0.4, 0, 0), welded.

So only j1 and j2 are "planar" (parallel vertical axes); the name says what the chain is made of.
No joint limits, no effort limits, no damping (like the paper's model); one SimpleTransmission per
joint, since Drake's URDF parser makes actuators only from <transmission> elements (order j1, j2,
slide, j4). Total mass 20 + 1 + 1 + 0.5 + 0.5 = 23 kg. Link length sum from j1 at slide = s:
0.5 + 0.5 + s + 0.3 + 0.4 = 1.7 + s [m].

``PLANAR_4R_INITIAL`` and ``PLANAR_4R_PATH`` are a start and a desired circle (the scenario
file's ``initial_joint_positions`` and ``trajectory`` fields) for this robot, chosen by hand and
checked with pydrake (base at rest at the origin, identity orientation, joints at rest):
    * the tip at t = 0 is 0.092 m from y_d(0) = center + radius (1, 0, 0);
    * every point of the circle is 0.89 to 1.38 m from j1, at least 0.42 m inside the 1.8 m link
      length sum at the initial slide = 0.1 m;
    * the smallest singular value of the tip's own 3 x 4 Jacobian (over j1, j2, slide, j4) is
      0.37 at t = 0 (cond 5.2).
A 100 s closed-loop computed-torque run (Kp = 10, Kd = 50, continuous plant) tracked the whole
circle (|e| 2e-3 m at 20 s, 2e-10 m at 100 s) with the smallest singular value of J M^-1 B at
least 0.82. The 20 kg base turns a lot (yaw up to 20-60 degrees, depending on the null-space
term) and the slide runs negative (to about -0.6 m, i.e. link3 slides back inside link2: no
limits, no collision geometry); with no null-space term in the controller j1 and j2 also wander
by about 2 rad.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ffsat_drake.config import (
    CircleTrajectory,
    EndEffector,
    Robot,
    Scenario,
    load_scenarios,
    validate,
)
from ffsat_drake.plant import joint_names

#: The shipped robots (``--robot NAME``), and with them the test-only model.
SHIPPED = ["paper", "dual_arm", "redundant_7dof", "paper_wheels"]
ROBOTS = [*SHIPPED, "planar_4r"]

_ROD = """  <link name="{name}">
    <inertial>
      <origin xyz="{half} 0 0" rpy="0 0 0"/>
      <mass value="{mass}"/>
      <!-- thin rod: {mass} * {length}^2 / 12 across, 0 about its axis -->
      <inertia ixx="0" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>
    </inertial>
  </link>
"""


def _rod(name: str, mass: float, length: float) -> str:
    return _ROD.format(
        name=name, mass=mass, length=length, half=length / 2, i=repr(mass * length**2 / 12)
    )


def _joint(name: str, kind: str, parent: str, child: str, xyz: str, axis: str) -> str:
    return f"""  <joint name="{name}" type="{kind}">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{xyz}" rpy="0 0 0"/>
    <axis xyz="{axis}"/>
  </joint>
"""


def _transmission(joint: str) -> str:
    return f"""  <transmission name="{joint}_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="{joint}">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="{joint}_motor">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
"""


def planar_4r_prismatic_urdf() -> str:
    """URDF text of the test robot described in this module's docstring: free base ``body``,
    joints ``j1`` (revolute), ``j2`` (revolute), ``slide`` (prismatic), ``j4`` (revolute), all
    actuated, and the frame ``tip``. Load it with ``Parser(plant).AddModelsFromString(text,
    "urdf")``."""
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- test-only robot: tests/robot_models.py (numbers made up for the tests) -->\n",
        '<robot name="planar_4r_prismatic">\n',
        """  <link name="body">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="20"/>
      <!-- 20 * (0.4^2 + 0.4^2) / 12 -->
      <inertia ixx="0.5333333333333333" ixy="0" ixz="0" iyy="0.5333333333333333" iyz="0"
               izz="0.5333333333333333"/>
    </inertial>
  </link>
""",
        _joint("j1", "revolute", "body", "link1", "0.1 0 0.2", "0 0 1"),
        _rod("link1", 1.0, 0.5),
        _joint("j2", "revolute", "link1", "link2", "0.5 0 0", "0 0 1"),
        _rod("link2", 1.0, 0.5),
        _joint("slide", "prismatic", "link2", "link3", "0.5 0 0", "1 0 0"),
        _rod("link3", 0.5, 0.3),
        _joint("j4", "revolute", "link3", "link4", "0.3 0 0", "0 1 0"),
        _rod("link4", 0.5, 0.4),
        """  <joint name="tip_weld" type="fixed">
    <parent link="link4"/>
    <child link="tip"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
""",
    ]
    parts += [_transmission(j) for j in ("j1", "j2", "slide", "j4")]
    parts.append("</robot>\n")
    return "".join(parts)


#: Initial joint positions [rad, slide in m] for the test robot (see the module docstring).
PLANAR_4R_INITIAL = {"j1": 0.9, "j2": -1.42, "slide": 0.1, "j4": 0.38}

#: The desired circle for the test robot's ``tip`` (the scenario ``trajectory`` fields; omega is
#: the paper's 0.03 pi rad/s).
PLANAR_4R_PATH = {
    "center": [1.2, -0.2, 0.0],
    "radius": 0.25,
    "omega": 0.03 * math.pi,
    "normal": [0.0, 0.0, 1.0],
}


def planar_4r_robot(path) -> Robot:
    """The 4-joint model (written to ``path``) with its start and circle."""
    return Robot(
        model_file=str(path),
        base_body="body",
        initial_joint_positions=dict(PLANAR_4R_INITIAL),
        end_effectors=[EndEffector(frame="tip", trajectory=CircleTrajectory(**PLANAR_4R_PATH))],
    )


def robot_scenario(name: str, planar_4r_file, scenario_id: int = 0) -> Scenario:
    """Scenario ``scenario_id`` of Table 1 on the robot ``name`` (one of :data:`ROBOTS`)."""
    if name == "planar_4r":
        base = load_scenarios()[scenario_id]
        return validate(dataclasses.replace(base, robot=planar_4r_robot(planar_4r_file)))
    return load_scenarios(robot=name)[scenario_id]


def random_state(plant, rng) -> np.ndarray:
    """A state near the initial pose: joints ± 0.3, a random base attitude, position and
    velocity, joint rates ± 0.2."""
    context = plant.CreateDefaultContext()
    q = plant.GetPositions(context).copy()
    base = plant.GetFloatingBaseBodies().pop()
    start = plant.get_body(base).floating_positions_start()
    quaternion = rng.normal(size=4)
    q[start : start + 4] = quaternion / np.linalg.norm(quaternion)
    q[start + 4 : start + 7] = rng.uniform(-0.5, 0.5, 3)
    joints = [plant.GetJointByName(n).position_start() for n in joint_names(plant)]
    q[joints] += rng.uniform(-0.3, 0.3, len(joints))
    v = rng.uniform(-0.2, 0.2, plant.num_velocities())
    return np.concatenate([q, v])
