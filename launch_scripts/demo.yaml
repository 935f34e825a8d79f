# `wncs demo`: the centralized suite of centralized.yaml on the demo scenario (the (6.1)
# sensor faults on a compressed time axis, thesis-like noise, 120 s of plant time).
launch:
  scenario: ../params/scenarios/demo.yaml
  mode: lockstep
  composed: false
  supervisor: {sensor_threshold: 0.02, actuator_threshold: 1.0e-5, persistence_s: 2.0}
