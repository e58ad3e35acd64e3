# Your own robot: copy this file next to your model, set model_file and base_body (its one free
# body), name your joints' start positions and your tool frame(s), then move each circle where
# your arm reaches; run it with: python -m ffsat_drake.run --config own_robot.yaml
#
# The paper's nine Table 1 scenarios (noise bounds, seeds, gains Kp = 10, Kd = 50) moved onto
# arm4.urdf (a 60 kg box satellite with a yaw-pitch-pitch-pitch arm, made up for this example):
# `defaults:` is applied over every scenario. Chosen for this file and checked with pydrake (base
# at rest at the origin, identity orientation, joints at rest): the gripper starts 0.096 m from
# y_d(0) = center + radius (1, 0, 0) = (1.8, 0, 0.5) m; every circle point is 1.02 to 1.61 m
# from the yaw joint, at least 0.59 m inside the 2.2 m reach; the gripper's own 3 x 4 Jacobian
# has its smallest singular value 0.56 at t = 0 (cond 3.4) and 0.53 to 0.67 along the circle.
# omega = 0.03 pi = 0.09424777960769379 rad/s (the paper's: one lap in 66.7 s).

defaults:
  robot:
    model_file: arm4.urdf              # relative to this file's folder
    base_body: bus
    initial_joint_positions: {yaw: 0.03, pitch1: -0.76, pitch2: 1.1, pitch3: 0.69}
    end_effectors:
      - frame: gripper
        task: position                 # 3 outputs (gripper/x, /y, /z) for 4 joints
        trajectory: {center: [1.5, 0.0, 0.5], radius: 0.3, omega: 0.09424777960769379,
                     normal: [0, 0, 1]}
  # n = 4 joints > m = 3 outputs: one joint-space direction (the elbow's self-motion) is left
  # free by the task; damp_joints damps it at null_space_gain [1/s] (the default, made explicit).
  controller: !IoDecoupling {null_space: damp_joints, null_space_gain: 1.0}
