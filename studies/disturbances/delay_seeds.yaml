# The delay study's mean error along the motion (n̄_t, delay_vs_prediction.py) with 60 seeds at
# 0 and 20 ms: the first 20 are the delay study's own runs, 40 more decide whether n̄_t is 0.
config: scenarios.yaml
scenarios: [61]
seeds: 60
vary:
  measurement_delay: [0, 20]
