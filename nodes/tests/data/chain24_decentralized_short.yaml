# The 24-tank chain decentralized (params/scenarios/tank_chain_decentralized.yaml) for the
# DDS-vs-in-process test: the structured design at a fixed gamma (one solve, in the node
# process and again in the test), a control station per tank, noise, 5 % random loss and a
# sensor fault on tank12, the middle of the chain, within 120 periods (18 s of plant time).
# Paths are relative to this file.
design:
  plant: ../../../params/plants/tank_chain_24.yaml
  residuals: shared
  method: structured
  gamma: 3.0e4
scenario:
  plant: ../../../params/plants/tank_chain_24.yaml
  periods: 120
  plant_model: nonlinear
  warmup_s: 0.5
  controller: {kp: 5.0e-4, ki: 0.5e-4, integral: per_second}
  estimator: observer
  noise: {seed: 7, process_std: 1.0e-5, measurement_std: 1.0e-4}
  random_loss: {probability: 0.05, seed: 19}
  faults:
    - {channel: tank12.sensor, value: 0.05, start_period: 20, end_period: 100}
