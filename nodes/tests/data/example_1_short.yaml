# Example 1 (params/plants/example_1.yaml, a `coupled_lti` plant: rates 8, 12, 24 ms) for the
# DDS-vs-in-process tests of the `subsystem` nodes: the PI on s1, a step profile on s2,
# process and measurement noise, 5 % random loss, the sensor fault on s1 and the actuator
# fault on s2 within 300 periods (7.2 s). Paths are relative to this file.
scenario:
  plant: ../../../params/plants/example_1.yaml
  periods: 300
  warmup_s: 0.5
  inputs:
    - {subsystem: s1, pi: {output: 0, setpoint: 1.0, kp: 1.0, ki: 1.0, min: -5.0, max: 5.0}}
    - {subsystem: s2, steps: [{from_period: 0, value: 0.4}, {from_period: 150, value: 0.8}]}
  estimator: krein_augmented
  krein_augmented: {gamma: 100.0, horizon: continuous, fault_weight: 0.1}
  noise: {seed: 3, process_std: 0.001, measurement_std: 0.002}
  random_loss: {probability: 0.05, seed: 17}
  faults:
    - {channel: s1.sensor, value: 0.2, start_period: 40, end_period: 200}
    - {channel: s2.actuator, value: 0.3, start_period: 120, end_period: 260}
