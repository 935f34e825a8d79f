# noisy_short.yaml with the MCU re-linearising its model (relinearise: 0.5 mm, small
# enough to fire within 300 periods), for the DDS-vs-in-process tests. Paths are relative
# to this file.
scenario:
  plant: ../../../params/plants/three_tank.yaml
  schedule: ../../../params/schedules/sampling.yaml
  periods: 300
  plant_model: nonlinear
  warmup_s: 0.5
  controller: {kp: 5.0e-4, ki: 0.5e-4, integral: per_second}
  estimator: krein_augmented
  krein_augmented: {gamma: 300.0, horizon: continuous, pi0: 1.0, pi0_fault: 1.0, fault_weight: 0.1, fault_leak: 1.0, process_weight: 1.0, measurement_weight: 1.0, relinearise: 0.0005}
  noise: {seed: 3, process_std: 1.0e-4, measurement_std: 5.0e-4}
  random_loss: {probability: 0.05, seed: 11}
  faults:
    - {channel: tank1.sensor, value: 0.07, start_period: 40, end_period: 200}
    - {channel: tank2.sensor, value: 0.05, shape: ramp, start_period: 80, end_period: 260}
    - {channel: tank3.sensor, value: -0.05, shape: intermittent, on_periods: 10, off_periods: 15, start_period: 100, end_period: 290}
