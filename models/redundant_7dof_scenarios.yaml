# The paper's nine Table 1 scenarios (paper_scenarios.yaml) moved onto the 7-DOF KUKA iiwa 14
# satellite, models/redundant_7dof.urdf: `defaults:` is applied over every scenario; the noise
# bounds and seeds stay the paper's. A relative model_file is relative to this file's folder
# (models/).
#
# Where the numbers come from (chosen for this file and checked with pydrake; none is from the
# paper except what is said to be):
#   * Task: the full pose of `tool` (6 outputs, position then orientation) with 7 joints: one
#     degree of redundancy. The desired orientation holds the initial R_WE (no `orientation:`
#     rate), which has the tool pointing straight down (-Z, within 0.1 degree).
#   * Circle: horizontal (normal +Z), centre (0.78, 0, 0.6) m, i.e. 0.58 m in front of joint 1's
#     axis and 0.2 m above the base's top face, radius 0.12 m (smaller than the paper's 0.5 m:
#     the iiwa reaches 1.15 m from joint 1, and with the tool held pointing down the
#     shoulder-wrist distance must stay within about [0.45, 0.75] m of the 0.82 m upper arm +
#     forearm to keep the elbow away from the stretched-out singularity; 0.12 m leaves room for
#     the base's own motion), omega = 0.03 pi rad/s (the paper's).
#   * Initial angles: an elbow-up posture in the vertical XZ plane (joints 3 and 5 at 0, joints 1
#     and 7 at -0.08 rad), from an inverse kinematics solve of the tool pointing down at
#     y_d(0) + (-0.06, -0.05, 0.06) m, rounded to 0.01 rad.
#   * Checked at t = 0 (base at rest at the origin, identity orientation, joints at rest): the
#     tool is 0.099 m from y_d(0) = center + radius (1, 0, 0); every circle point is 0.46 to
#     0.70 m from joint 1, at least 0.45 m inside the 1.1485 m link length sum (joint 1 to the
#     flange); the smallest singular value of the arm's own 6 x 7 Jacobian (position rows in m,
#     orientation rows in rad) is 0.20 (cond 9.2) and stays in [0.17, 0.27] along the circle
#     with the orientation held (base held at the origin; shoulder-wrist distance 0.46 to 0.70 m
#     of the 0.82 m stretched length; every joint within the real iiwa's limits, which the model
#     itself does not have).
#   * Redundancy: the task leaves one joint-space direction free; a controller without a
#     null-space term lets joints 3 and 5 spin up (tens of rad in 100 s in a check); with
#     null-space damping they stay within about 1.2 rad.
# omega = 0.03 pi = 0.09424777960769379 rad/s.

defaults:
  robot:
    model_file: redundant_7dof.urdf
    base_body: base_link
    initial_joint_positions: {iiwa_joint_1: -0.08, iiwa_joint_2: 0.88, iiwa_joint_3: 0.0,
                              iiwa_joint_4: -1.34, iiwa_joint_5: 0.0, iiwa_joint_6: 0.92,
                              iiwa_joint_7: -0.08}
    end_effectors:
      - frame: tool
        task: pose                     # 6 outputs: p_WE, then the orientation of R_WE
        trajectory: {center: [0.78, 0.0, 0.6], radius: 0.12, omega: 0.09424777960769379,
                     normal: [0, 0, 1]}
  # The iiwa's last link has 0.001 kg m² about its axis and the tool is massless, so Ḡ's largest
  # singular value is ~1000 (rad/s² per N m) while its smallest is ~0.13 along the path:
  # cond(Ḡ) ~ 1e4 is this arm's normal, not a singularity. Guard on σ_min instead.
  controller: !IoDecoupling {max_condition_number: 1.0e+6, min_singular_value: 0.01}
