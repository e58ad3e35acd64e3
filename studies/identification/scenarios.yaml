# The identification study's scenarios: the issue's 8.75 kg object (25 % of the base's 35 kg),
# 0.05 kg m² about each axis, its centre of mass 5 cm out from the end effector, identified
# over the first 10 s while the reference is held at its start (plus the excitation), the
# circle starting at the window's end and run for 100 s (110 s in all). Each on a Table 1
# noise class; a torque limit above what a stable run needs, as in the disturbance studies,
# so that a diverging loop stops at its singularity instead of crawling.
defaults:
  payload: {mass: 8.75, inertia: [0.05, 0.05, 0.05], offset: [0.05, 0.0, 0.0], known: identified}
  identification: !Momentum {start: 0.0, duration: 10.0, excitation: 0.05}
  trajectory_start: 10.0
  duration: 110.0
  torque_limit: 50.0

scenario_90:   # the issue's scenario: no noise (Table 1's scenario 0)
  description: identified payload, no noise
  noise: {delta_q: 0.0, delta_v: 0.0, delta_u: 0.0}

scenario_94:   # Table 1's scenario 4: large state noise
  description: identified payload, large state noise
  noise: {delta_q: 1.0e-2, delta_v: 1.0e-3, delta_u: 0.0}

scenario_97:   # Table 1's scenario 7: small torque noise
  description: identified payload, small torque noise
  noise: {delta_q: 0.0, delta_v: 0.0, delta_u: 1.0e-3}

scenario_98:   # scenario 7's torque noise with a star tracker and a gyro on the base
  description: identified payload, small torque noise, star tracker and gyro
  noise: {delta_q: 0.0, delta_v: 0.0, delta_u: 1.0e-3}
  base_sensor: !BaseNoise {attitude: 1.0e-4, rate: 1.0e-5, distribution: gaussian}
