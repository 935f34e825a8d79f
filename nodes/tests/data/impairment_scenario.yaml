# The two-namespace impairment test (nodes/tests/impairment.rs): the centralized suite in
# realtime for 1000 periods (24 s of plant time on 1 ms slots), with noise and two sensor
# faults inside the window, so the estimate errors under network loss and delay mean
# something. No random loss of its own: every loss comes from the impaired veth link.
scenario:
  plant: ../../../params/plants/three_tank.yaml
  schedule: ../../../params/schedules/sampling.yaml
  periods: 1000
  plant_model: nonlinear
  warmup_s: 0.5
  controller: {kp: 5.0e-4, ki: 0.5e-4, integral: per_second}
  estimator: krein_augmented
  krein_augmented: {gamma: 300.0, horizon: continuous, pi0: 1.0, pi0_fault: 1.0, fault_weight: 0.1, fault_leak: 1.0, process_weight: 1.0, measurement_weight: 1.0}
  noise: {seed: 3, process_std: 1.0e-4, measurement_std: 5.0e-4}
  faults:
    - {channel: tank1.sensor, value: 0.07, start_period: 100, end_period: 600}
    - {channel: tank3.sensor, value: -0.05, start_period: 400, end_period: 900}
