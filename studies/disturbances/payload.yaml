# An unknown payload of 0-50 % of the base's 35 kg, without and with the integral term; the
# object's inertia is 0.05 kg m² about each axis at every mass (scenario 62), so the small
# masses (0.25-2.5 %) are a light but wide object.
config: scenarios.yaml
scenarios: [62]
seeds: 20
vary:
  payload.mass: [0.0, 0.0875, 0.175, 0.35, 0.875, 1.75, 3.5, 7.0, 10.5, 14.0, 17.5]
  controller.ki: [0.0, 2.0]
