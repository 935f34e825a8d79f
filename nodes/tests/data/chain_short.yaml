# The six-tank chain (params/plants/tank_chain.yaml) for the DDS-vs-in-process tests: noise,
# 5 % random loss, a step sensor fault on a pumped tank and a ramp on one between, an
# actuator fault on the last tank's pump that the model does not know: 150 periods (6.3 s of
# plant time).
scenario:
  plant: ../../../params/plants/tank_chain.yaml
  periods: 150
  plant_model: nonlinear
  warmup_s: 0.5
  controller: {kp: 5.0e-4, ki: 0.5e-4, integral: per_second}
  estimator: krein_augmented
  krein_augmented: {gamma: 300.0, horizon: continuous, fault_weight: 0.1}
  noise: {seed: 5, process_std: 1.0e-4, measurement_std: 5.0e-4}
  random_loss: {probability: 0.05, seed: 13}
  faults:
    - {channel: tank1.sensor, value: 0.07, start_period: 20, end_period: 120}
    - {channel: tank4.sensor, value: -0.04, shape: ramp, start_period: 40, end_period: 140}
    - {channel: tank6.actuator, value: 1.0e-5, start_period: 60, end_period: 100}
