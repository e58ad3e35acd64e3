# the effective campaign: python -m ffsat_drake.sweep --campaign this_file
scenarios: [94]
seeds: 20
scale_noise: [1.0]
config: ../scenarios.yaml
vary:
  payload.mass: [0.875, 8.75]
  payload.known: [true, identified, false]
