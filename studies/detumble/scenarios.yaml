# The detumbling study's scenarios (issue #31, point 5): the shipped box (models/target_box.sdf,
# 20 kg) tumbling at 5 deg/s about a skew axis, (0.3, 0.5, 0.8)/|.|, caught at t = 0 by the
# paper's robot with the paper_wheels wheels (three 0.05 kg m² wheels, 15 N m, 600 rad/s; the
# base's attitude held by the approach law): the box starts with its handle frame on the end
# effector at the initial pose, axes aligned, and the handle's origin at rest (the box's
# velocity is -ω × p_TH), so the weld switches on at once and the run measures what comes after:
# the hold law (capture.hold_bandwidth 2 rad/s, the default) stopping the arm and, through the
# wheels, the stack. The numbers below are tests/test_detumble.py's spinning_box(5.0) to 12
# digits. Each on a Table 1 noise class.
defaults:
  duration: 8.0
  reaction_wheels: {axes: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], inertia: 0.05, max_torque: 15.0,
                    max_speed: 600.0}
  base_task: attitude
  target:
    model_file: ../../models/target_box.sdf
    position: [3.046300579264, -0.089807808841, -0.119400258327]
    rpy: [1.570796326795, 0.3, -0.4]
    velocity: [0.00330263859, 0.017467286898, -0.012155543783]
    angular_velocity: [0.026445731775, 0.044076219625, 0.070521951399]

scenario_90:   # Table 1's scenario 0: no noise
  description: box at 5 deg/s held, wheels, no noise
  noise: {delta_q: 0.0, delta_v: 0.0, delta_u: 0.0}

scenario_91:   # Table 1's scenario 1: small state noise
  description: box at 5 deg/s held, wheels, small state noise
  noise: {delta_q: 1.0e-4, delta_v: 1.0e-5, delta_u: 0.0}

scenario_94:   # Table 1's scenario 4: large state noise
  description: box at 5 deg/s held, wheels, large state noise
  noise: {delta_q: 1.0e-2, delta_v: 1.0e-3, delta_u: 0.0}

scenario_97:   # Table 1's scenario 7: small torque noise
  description: box at 5 deg/s held, wheels, small torque noise
  noise: {delta_q: 0.0, delta_v: 0.0, delta_u: 1.0e-3}
