# The paper's nine Table 1 scenarios (paper_scenarios.yaml) moved onto the dual-arm satellite,
# models/dual_arm.sdf: `defaults:` is applied over every scenario; the noise bounds and seeds
# stay the paper's. A relative model_file is relative to this file's folder (models/).
#
# Where the numbers come from (chosen for this file and checked with pydrake; none is from the
# paper except what is said to be):
#   * Left arm: the paper's scenario (section 7) turned about the left mount's vertical axis by
#     about 0.3 rad, to take the two arms' circles apart (the paper's centre (2.3, 0.1, 0) for
#     both arms would make the two tips meet). Radius 0.5 m and |omega| = 0.03 pi rad/s are the
#     paper's; centre (2.2, 0.7, 0) m (2.06 m from the mount horizontally, the paper's 2.10 m).
#     Initial angles (0.85, -1.0, -0.3) rad: the paper's (0.6, -1.0, -0.3) with joint 1 turned
#     by 0.25 rad.
#   * Right arm: the mirror image about the base's XZ plane (y -> -y): centre (2.2, -0.7, 0),
#     omega = -0.03 pi (clockwise), angles (-q1, -q2, q3) (the mirror of posture (q1, q2, q3) of
#     the paper's chain; see the header of dual_arm.sdf). The whole robot then stays
#     mirror-symmetric, so the arms' reaction moments on the base about Z (and X) cancel: the
#     base only pitches (about Y) and moves in X and Z.
#   * Checked at t = 0 (base at rest at the origin, identity orientation, joints at rest): each
#     tool is 0.112 m from its y_d(0) = center + radius (1, 0, 0) (the paper: 0.110 m); every
#     circle point is 1.58 to 2.57 m from its arm's joint 1, at least 0.43 m inside the 3 m link
#     length sum (the paper: 0.39 m); the smallest singular value of each arm's own 3 x 3
#     Jacobian is 0.48 (cond 6.8, as at the paper's start) and stays in [0.54, 0.67] along the
#     circle (base held at the origin).
#   * The circles: left y in [0.2, 1.2] m, right y in [-1.2, -0.2] m: the tips stay >= 0.4 m
#     apart, and in a closed-loop check neither arm crossed y = 0.2 m in the base frame.
# omega = 0.03 pi = 0.09424777960769379 rad/s.

defaults:
  robot:
    model_file: dual_arm.sdf
    base_body: base
    initial_joint_positions: {left_joint1: 0.85, left_joint2: -1.0, left_joint3: -0.3,
                              right_joint1: -0.85, right_joint2: 1.0, right_joint3: -0.3}
    end_effectors:
      - frame: left_tool
        task: position                 # 3 outputs: p_WE
        trajectory: {center: [2.2, 0.7, 0.0], radius: 0.5, omega: 0.09424777960769379,
                     normal: [0, 0, 1]}
      - frame: right_tool
        task: position
        trajectory: {center: [2.2, -0.7, 0.0], radius: 0.5, omega: -0.09424777960769379,
                     normal: [0, 0, 1]}
