# Example 1 (Fig. 3.3) as a closed loop: the general coupled plant (3.6) of
# params/plants/example_1.yaml, rates T_cyc = 8, 12, 24 ms, simulated exactly per slot
# (matrix exponential of each sub-system, neighbours held at their last samples).
# Centralized fault estimation (the fault-augmented Krein filter, reading 8) of a sensor
# fault on s1 and an actuator fault on s2. Paths are relative to this file.
# Run: wncs simulate --scenario params/scenarios/example_1_centralized.yaml --out out/example_1
scenario:
  plant: ../plants/example_1.yaml
  periods: 6000                     # 144 s (T_period = 24 ms)
  warmup_s: 10                      # excluded from the fault-free statistics
  initial_state: {s1: [0.0, 0.0], s2: [0.0], s3: [0.0]}
  inputs:                           # one law per input (u_1 of s1, u_2 of s2; s3 has none)
    - {subsystem: s1, pi: {output: 0, setpoint: 1.0, kp: 1.0, ki: 1.0, min: -5.0, max: 5.0}}
    - {subsystem: s2, steps: [{from_period: 0, value: 0.4}, {from_period: 3000, value: 0.8}]}
  estimator: krein_augmented
  krein_augmented:
    gamma: 100.0
    horizon: continuous
    pi0: 1.0
    pi0_fault: 1.0
    fault_weight: 0.1
    fault_leak: 1.0
  noise: {seed: 1, process_std: 0.001, measurement_std: 0.002}
  faults:                           # channel units (the plant file's fault_channels)
    - {channel: s1.sensor, value: 0.2, start_period: 1000, end_period: 2500}
    - {channel: s2.actuator, value: 0.3, start_period: 3500, end_period: 5000}
