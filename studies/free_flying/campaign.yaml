# the effective campaign: python -m ffsat_drake.sweep --campaign this_file
scenarios: [0, 1, 4, 7, 8]
seeds: 7
scale_noise: [1.0]
robot: paper_wheels
laws: [io_decoupling]
