# the effective campaign: python -m ffsat_drake.sweep --campaign this_file
scenarios: [0, 1, 2, 3, 4, 5, 6, 7, 8]
seeds: 15
scale_noise: [1.0]
robot: paper_wheels
laws: [io_decoupling]
