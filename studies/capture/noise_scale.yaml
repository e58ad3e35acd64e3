# Where the capture starts failing under noise: the 5 deg/s box under Table 1's scenario 4
# (scenarios.yaml, scenario 142, with the vision tracker's noise on the target) with the
# joints' state noise scaled 2, 4 and 8 times (scale_noise multiplies delta_q, delta_v and
# delta_u; the target sensor's noise stays at its stated levels), 20 seeds each. Run:
#   python -m ffsat_drake.sweep --campaign studies/capture/noise_scale.yaml --out studies/capture/noise_scale --jobs 1
config: scenarios.yaml
scenarios: [142]
seeds: 20
scale_noise: [2.0, 4.0, 8.0]
