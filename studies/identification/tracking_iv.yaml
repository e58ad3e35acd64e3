# The 0.875 kg object identified by the instrumental-variable estimator, then tracking the
# circle, on the first 5 of tracking.yaml's 20 seeds (the same run keys: the estimator is not a
# scenario field, so run it into a new --out and set it against tracking/campaign.csv's known
# rows seed by seed; README.md).
config: scenarios.yaml
scenarios: [94]
seeds: 5
vary:
  payload.mass: [0.875]
  payload.known: [identified]
