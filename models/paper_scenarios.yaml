# The paper's nine scenarios: Table 1 of "Input-output decoupling for a 3D free-floating
# satellite with a 3R manipulator with state and input disturbances", section 6, as data.
#
# Each scenario_<id> gives the half-widths of the uniform (homogeneous) noise (`noise:`):
#   delta_q  δ0 on each measured joint angle q_r   [rad]
#   delta_v  δ1 on each measured joint rate q̇_r    [rad/s]
#   delta_u  δu on each applied joint torque u      [N m]
# i.e. δ0 ~ U[-delta_q, delta_q], ... (Table 1 writes them as [-10^-4; 10^-4] etc.), and a
# fixed noise seed, 1000 + id, so the figures are reproducible.
#
# Every other field takes the ffsat_drake.config.Scenario default (the paper's section 7:
# Kp = 10, Kd = 50, the circle r = 0.5 m, ω = 0.03π rad/s, centre (2.3, 0.1, 0) m; the README's
# table of what the paper leaves open: 100 s, sampled controller at 1 ms, noise drawn every 1 ms,
# log every 10 ms).
#
# Classes (section 6): no noise (0); state noise only (1, 4); state and torque noise
# (2, 3, 5, 6); torque noise only (7, 8).

scenario_0:
  description: no noise (reference)
  noise: {delta_q: 0.0, delta_v: 0.0, delta_u: 0.0}
  seed: 1000

scenario_1:
  description: small state noise
  noise: {delta_q: 1.0e-4, delta_v: 1.0e-5, delta_u: 0.0}
  seed: 1001

scenario_2:
  description: small state noise, small torque noise
  noise: {delta_q: 1.0e-4, delta_v: 1.0e-5, delta_u: 1.0e-3}
  seed: 1002

scenario_3:
  description: small state noise, large torque noise
  noise: {delta_q: 1.0e-4, delta_v: 1.0e-5, delta_u: 1.0e-2}
  seed: 1003

scenario_4:
  description: large state noise
  noise: {delta_q: 1.0e-2, delta_v: 1.0e-3, delta_u: 0.0}
  seed: 1004

scenario_5:
  description: large state noise, small torque noise
  noise: {delta_q: 1.0e-2, delta_v: 1.0e-3, delta_u: 1.0e-3}
  seed: 1005

scenario_6:
  description: large state noise, large torque noise
  noise: {delta_q: 1.0e-2, delta_v: 1.0e-3, delta_u: 1.0e-2}
  seed: 1006

scenario_7:
  description: small torque noise
  noise: {delta_q: 0.0, delta_v: 0.0, delta_u: 1.0e-3}
  seed: 1007

scenario_8:
  description: large torque noise
  noise: {delta_q: 0.0, delta_v: 0.0, delta_u: 1.0e-2}
  seed: 1008
