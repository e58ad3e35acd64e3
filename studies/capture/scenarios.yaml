# The capture study's scenarios (issue #31): the shipped box (models/target_box.sdf, 20 kg)
# with its handle 5 cm from the paper arm's end effector (along the world's y) and its axes
# along the end effector's at t = 0, at rest in translation and tumbling about the direction
# of the issue's example, (0.02, 0, 0.05)/|.| (not a principal axis: it nutates), at 0, 2, 5
# and 10 deg/s; caught by the weld at its default tolerances (5 mm, 5 mm/s) with the law at
# kp = 100, kd = 20 (critically damped at 10 rad/s). Each run ends one log period after the
# weld holds (capture.end: grasp) or at 3 s without a grasp. Ids: 1<class><rate>, the class
# 0 (no noise), 1 (the target sensor's noise alone), 2 (Table 1's scenario 1 and it), 4
# (Table 1's scenario 4 and it); the rate 0, 1, 2, 3 for 0, 2, 5, 10 deg/s, and 4, 5 for 20
# and 40 deg/s (classes 0 and 4 only: past the field's 10 deg/s, to see whether the rate
# tells). The vision
# tracker's levels are target.DEFAULT_*_NOISE: 1 mm, 1 mrad, 0.5 mrad/s, 1 mm/s (sigma),
# at 10 Hz. The end effector at t = 0: p_WE = [2.826319785194, 0.003198579144, -0.045520206661], rpy [1.570796326795, 0.3, -0.4].
defaults:
  duration: 3.0
  controller: !IoDecoupling {kp: 100.0, kd: 20.0}
  capture: {end: grasp}
  target:
    model_file: ../../models/target_box.sdf
    position: [3.046300579264, -0.039807808841, -0.119400258327]
    rpy: [1.570796326795, 0.3, -0.4]

scenario_100:
  description: 0 deg/s, no noise (Table 1's 0), exact target sensor
  noise: {delta_q: 0, delta_v: 0, delta_u: 0}
  target:
    angular_velocity: [0.0, 0.0, 0.0]

scenario_101:
  description: 2 deg/s, no noise (Table 1's 0), exact target sensor
  noise: {delta_q: 0, delta_v: 0, delta_u: 0}
  target:
    angular_velocity: [0.012963980227, 0.0, 0.032409950568]

scenario_102:
  description: 5 deg/s, no noise (Table 1's 0), exact target sensor
  noise: {delta_q: 0, delta_v: 0, delta_u: 0}
  target:
    angular_velocity: [0.032409950568, 0.0, 0.08102487642]

scenario_103:
  description: 10 deg/s, no noise (Table 1's 0), exact target sensor
  noise: {delta_q: 0, delta_v: 0, delta_u: 0}
  target:
    angular_velocity: [0.064819901136, 0.0, 0.16204975284]

scenario_110:
  description: 0 deg/s, no joint noise, the vision tracker's noise on the target
  noise: {delta_q: 0, delta_v: 0, delta_u: 0}
  target:
    angular_velocity: [0.0, 0.0, 0.0]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_111:
  description: 2 deg/s, no joint noise, the vision tracker's noise on the target
  noise: {delta_q: 0, delta_v: 0, delta_u: 0}
  target:
    angular_velocity: [0.012963980227, 0.0, 0.032409950568]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_112:
  description: 5 deg/s, no joint noise, the vision tracker's noise on the target
  noise: {delta_q: 0, delta_v: 0, delta_u: 0}
  target:
    angular_velocity: [0.032409950568, 0.0, 0.08102487642]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_113:
  description: 10 deg/s, no joint noise, the vision tracker's noise on the target
  noise: {delta_q: 0, delta_v: 0, delta_u: 0}
  target:
    angular_velocity: [0.064819901136, 0.0, 0.16204975284]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_120:
  description: 0 deg/s, Table 1's 1 (small state noise) and the vision tracker's noise
  noise: {delta_q: 0.0001, delta_v: 1e-05, delta_u: 0}
  target:
    angular_velocity: [0.0, 0.0, 0.0]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_121:
  description: 2 deg/s, Table 1's 1 (small state noise) and the vision tracker's noise
  noise: {delta_q: 0.0001, delta_v: 1e-05, delta_u: 0}
  target:
    angular_velocity: [0.012963980227, 0.0, 0.032409950568]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_122:
  description: 5 deg/s, Table 1's 1 (small state noise) and the vision tracker's noise
  noise: {delta_q: 0.0001, delta_v: 1e-05, delta_u: 0}
  target:
    angular_velocity: [0.032409950568, 0.0, 0.08102487642]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_123:
  description: 10 deg/s, Table 1's 1 (small state noise) and the vision tracker's noise
  noise: {delta_q: 0.0001, delta_v: 1e-05, delta_u: 0}
  target:
    angular_velocity: [0.064819901136, 0.0, 0.16204975284]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_140:
  description: 0 deg/s, Table 1's 4 (large state noise) and the vision tracker's noise
  noise: {delta_q: 0.01, delta_v: 0.001, delta_u: 0}
  target:
    angular_velocity: [0.0, 0.0, 0.0]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_141:
  description: 2 deg/s, Table 1's 4 (large state noise) and the vision tracker's noise
  noise: {delta_q: 0.01, delta_v: 0.001, delta_u: 0}
  target:
    angular_velocity: [0.012963980227, 0.0, 0.032409950568]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_142:
  description: 5 deg/s, Table 1's 4 (large state noise) and the vision tracker's noise
  noise: {delta_q: 0.01, delta_v: 0.001, delta_u: 0}
  target:
    angular_velocity: [0.032409950568, 0.0, 0.08102487642]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_143:
  description: 10 deg/s, Table 1's 4 (large state noise) and the vision tracker's noise
  noise: {delta_q: 0.01, delta_v: 0.001, delta_u: 0}
  target:
    angular_velocity: [0.064819901136, 0.0, 0.16204975284]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_104:
  description: 20 deg/s, no noise (Table 1's 0), exact target sensor
  noise: {delta_q: 0, delta_v: 0, delta_u: 0}
  target:
    angular_velocity: [0.129639802272, 0.0, 0.324099505679]

scenario_105:
  description: 40 deg/s, no noise (Table 1's 0), exact target sensor
  noise: {delta_q: 0, delta_v: 0, delta_u: 0}
  target:
    angular_velocity: [0.259279604544, 0.0, 0.648199011359]

scenario_144:
  description: 20 deg/s, Table 1's 4 (large state noise) and the vision tracker's noise
  noise: {delta_q: 0.01, delta_v: 0.001, delta_u: 0}
  target:
    angular_velocity: [0.129639802272, 0.0, 0.324099505679]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}

scenario_145:
  description: 40 deg/s, Table 1's 4 (large state noise) and the vision tracker's noise
  noise: {delta_q: 0.01, delta_v: 0.001, delta_u: 0}
  target:
    angular_velocity: [0.259279604544, 0.0, 0.648199011359]
    sensor: {position_noise: 1.0e-3, attitude_noise: 1.0e-3, angular_velocity_noise: 5.0e-4,
             velocity_noise: 1.0e-3}
