# decentralized_short.yaml with every control station re-linearising its observer's model
# (scenario.observer.relinearise: 0.5 mm, small enough to fire within 300 periods), for the
# DDS-vs-in-process tests. Paths are relative to this file.
design:
  plant: ../../../params/plants/three_tank.yaml
  schedule: ../../../params/schedules/sampling.yaml
  residuals: shared
  method: printed
scenario:
  plant: ../../../params/plants/three_tank.yaml
  schedule: ../../../params/schedules/sampling.yaml
  periods: 300
  plant_model: nonlinear
  warmup_s: 0.5
  controller: {kp: 5.0e-4, ki: 0.5e-4, integral: per_second}
  estimator: observer
  observer: {relinearise: 0.0005}
  noise: {seed: 3, process_std: 1.0e-4, measurement_std: 5.0e-4}
  random_loss: {probability: 0.05, seed: 11}
  faults:
    - {channel: tank1.sensor, value: 0.07, start_period: 60, end_period: 240}
