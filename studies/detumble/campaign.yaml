# the effective campaign: python -m ffsat_drake.sweep --campaign this_file
scenarios: [90, 91, 94, 97]
seeds: 3
scale_noise: [1.0]
config: scenarios.yaml
