# the effective campaign: python -m ffsat_drake.sweep --campaign this_file
scenarios: [100, 101, 102, 103, 104, 105, 110, 111, 112, 113, 120, 121, 122, 123,
  140, 141, 142, 143, 144, 145]
seeds: 20
scale_noise: [1.0]
config: scenarios.yaml
