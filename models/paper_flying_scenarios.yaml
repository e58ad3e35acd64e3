# The paper's nine Table 1 scenarios (paper_scenarios.yaml) on the paper's satellite with three
# orthogonal reaction wheels and twelve thrusters, which hold the base's position and attitude
# while the arm tracks the circle: `defaults:` is applied over every scenario; the noise bounds
# and seeds stay the paper's (the torque noise δu acts on the wheels too: they are actuators).
#
# Where the numbers come from (chosen for this file and checked with pydrake; none is from the
# paper):
#   * Wheels: paper_wheels_scenarios.yaml's (0.05 kg m², 15 N m, 600 rad/s).
#   * Thrusters: actuators.PAPER_BASE_THRUSTERS, two on each face of the 0.5 m cube, 0.2 m to
#     either side of its centre, pushing into the base: every wrench can be made. Holding the
#     base's position while the arm takes up the 11 cm start asks 5.8 N along y at t = 0 (two
#     thrusters push each way), so 5 N each (10 N a direction) keeps the law exact; Isp 220 s
#     (hydrazine).
#   * Task: base_task pose: the end effector's position (3 outputs) and the base's position and
#     orientation held at their start (6 more): m = 9 against n = 9 inputs (3 joints, 3 wheels
#     and the thrusters' 3 force rows: the wheels hold the attitude, the thrusters the
#     position), square.
#   * Momentum management: the thrusters unload the wheels when one passes 80 % of 600 rad/s
#     (the arm's circle alone takes them to 4.7 rad/s in 100 s on paper_wheels: it stays off in
#     Table 1's runs, and is there for longer ones).
#
# A second robot, not paper_wheels with thrusters: the paper_wheels runs (base_task attitude,
# no thrusters) keep their keys and arrays.

defaults:
  reaction_wheels: {axes: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], inertia: 0.05, max_torque: 15.0,
                    max_speed: 600.0}
  thrusters:
    positions: [[-0.25, 0.2, 0.0], [-0.25, -0.2, 0.0], [0.25, 0.2, 0.0], [0.25, -0.2, 0.0],
                [0.0, -0.25, 0.2], [0.0, -0.25, -0.2], [0.0, 0.25, 0.2], [0.0, 0.25, -0.2],
                [0.2, 0.0, -0.25], [-0.2, 0.0, -0.25], [0.2, 0.0, 0.25], [-0.2, 0.0, 0.25]]
    directions: [[1, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 1, 0],
                 [0, -1, 0], [0, -1, 0], [0, 0, 1], [0, 0, 1], [0, 0, -1], [0, 0, -1]]
    max_force: 5.0
    specific_impulse: 220.0
    unload_above: 0.8
    unload_rate: 0.5
  base_task: pose
