# Example 1 (Fig. 3.3) as a closed loop, decentralized: one control station per sub-system of
# params/plants/example_1.yaml, each with its own sensor, its observer (5.11) with shared
# residuals (Theorem 2, gains designed below) and the laws of its own inputs. A sensor fault
# on s1 and an actuator fault on s2. Paths are relative to this file.
# Design: wncs design --scenario params/scenarios/example_1_decentralized.yaml
# Run:    wncs simulate --scenario params/scenarios/example_1_decentralized.yaml --out out/example_1_dec
design:
  plant: ../plants/example_1.yaml
  residuals: shared
  method: reformulated
  gamma: null                       # minimise gamma
scenario:
  plant: ../plants/example_1.yaml
  periods: 6000                     # 144 s (T_period = 24 ms)
  warmup_s: 10                      # excluded from the fault-free statistics
  initial_state: {s1: [0.0, 0.0], s2: [0.0], s3: [0.0]}
  inputs:                           # one law per input (u_1 of s1, u_2 of s2; s3 has none)
    - {subsystem: s1, pi: {output: 0, setpoint: 1.0, kp: 1.0, ki: 1.0, min: -5.0, max: 5.0}}
    - {subsystem: s2, steps: [{from_period: 0, value: 0.4}, {from_period: 3000, value: 0.8}]}
  estimator: observer
  noise: {seed: 1, process_std: 0.001, measurement_std: 0.002}
  faults:                           # channel units (the plant file's fault_channels)
    - {channel: s1.sensor, value: 0.2, start_period: 1000, end_period: 2500}
    - {channel: s2.actuator, value: 0.3, start_period: 3500, end_period: 5000}
