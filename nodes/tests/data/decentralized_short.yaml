# A short, busy decentralized run for the DDS-vs-in-process tests: one control station per
# tank with the thesis's printed gains (`method: printed`: no LMI solve at start-up, which
# every node process would repeat), shared residuals (5.11), process and measurement noise,
# 5 % random loss on every station's sensor link, and the 7 cm sensor fault of tank 1
# within 300 periods (7.2 s of plant time). Paths are relative to this file.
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
  noise: {seed: 3, process_std: 1.0e-4, measurement_std: 5.0e-4}
  random_loss: {probability: 0.05, seed: 11}
  faults:
    - {channel: tank1.sensor, value: 0.07, start_period: 60, end_period: 240}
