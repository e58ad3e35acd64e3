# Measurement delay 0-10 ms (control periods of 1 ms), and on to where the loop stops tracking:
# the paper's gains have a delay margin of 31.3 ms less half a period (k = 31 is the first
# unstable delay; loop_analysis.delay_margin), so the grid runs to 40.
config: scenarios.yaml
scenarios: [61]
seeds: 20
vary:
  measurement_delay: [0, 1, 2, 4, 6, 8, 10, 15, 20, 25, 28, 30, 31, 32, 35, 40]
