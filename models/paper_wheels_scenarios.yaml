# The paper's nine Table 1 scenarios (paper_scenarios.yaml) on the paper's satellite with three
# orthogonal reaction wheels in its base, which hold the base's attitude while the arm tracks the
# circle: `defaults:` is applied over every scenario; the noise bounds and seeds stay the
# paper's (the torque noise δu acts on the wheels too: they are actuators).
#
# Where the numbers come from (chosen for this file and checked with pydrake; none is from the
# paper):
#   * Wheels: one per base axis (the base frame's x, y, z), each a 2 kg disc of axial inertia
#     0.05 kg m² (radius 0.22 m: it fits in the 0.5 m cube), actuators.DEFAULT_WHEEL_MASS.
#   * Task: base_task attitude: the end effector's position (3 outputs) and the base's
#     orientation held at its start (3 more): m = 6 against n = 6 actuators (3 joints and 3
#     wheels), the paper's square law.
#   * Limits: holding the base while the arm takes up the 11 cm start asks 11.7 N m of the z
#     wheel at t = 0 (0.96 and 1.0 N m of the others), then less than 0.02 N m after 1 s; the
#     wheels reach 4.7 rad/s (scenario 0, limits far away, 100 s). 15 N m keeps the law exact;
#     a limit below 11.7 N m saturates the start (logged as wheel_at_limit) and the base turns.
#     600 rad/s (5700 rpm, 30 N m s per wheel) is a usual speed limit, far above the 4.7 rad/s.

defaults:
  reaction_wheels: {axes: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], inertia: 0.05, max_torque: 15.0,
                    max_speed: 600.0}
  base_task: attitude
