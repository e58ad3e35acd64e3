# the effective campaign: python -m ffsat_drake.sweep --campaign this_file
scenarios: [142]
seeds: 20
scale_noise: [2.0, 4.0, 8.0]
config: ../scenarios.yaml
