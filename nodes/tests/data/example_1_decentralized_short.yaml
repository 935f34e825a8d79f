# Example 1 decentralized for the DDS-vs-in-process tests: a control station per sub-system
# of params/plants/example_1.yaml with the designed shared-residual observer (about 0.4 s to
# solve, in every node process), the laws of its own inputs, noise, 5 % random loss on every
# station's link and both faults within 300 periods (7.2 s). Paths are relative to this file.
design:
  plant: ../../../params/plants/example_1.yaml
  residuals: shared
  method: reformulated
scenario:
  plant: ../../../params/plants/example_1.yaml
  periods: 300
  warmup_s: 0.5
  inputs:
    - {subsystem: s1, pi: {output: 0, setpoint: 1.0, kp: 1.0, ki: 1.0, min: -5.0, max: 5.0}}
    - {subsystem: s2, steps: [{from_period: 0, value: 0.4}, {from_period: 150, value: 0.8}]}
  estimator: observer
  noise: {seed: 3, process_std: 0.001, measurement_std: 0.002}
  random_loss: {probability: 0.05, seed: 17}
  faults:
    - {channel: s1.sensor, value: 0.2, start_period: 40, end_period: 200}
    - {channel: s2.actuator, value: 0.3, start_period: 120, end_period: 260}
