# What the identified model does: an object identified in the first 10 s (the reference held)
# and then tracking the circle for 100 s, against the same object known to the controller
# from the start (the same hold, the same 110 s), under Table 1's scenario 4 noise (the
# largest state noise). 0.875 kg (2.5 % of the base): the heaviest of the payload study that a
# known model carries round the circle; 8.75 kg (25 %), the issue's object: known or
# identified, it stops at a dynamic singularity within 4 s of the circle (README.md). Unknown
# (false): what the new model is measured against.
config: scenarios.yaml
scenarios: [94]
seeds: 20
vary:
  payload.mass: [0.875, 8.75]
  payload.known: [true, identified, false]
