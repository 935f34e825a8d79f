# The centralized suite on the fault-free plant, with the fault injector proxying the
# level and pump command topics. Faults come from `faults:` (here the sensor faults of
# (6.1) as topic-level biases) and live from /fault_injection/command (see
# tests/python/inject_bias.py). Run: wncs launch launch_scripts/injection.yaml --out out/inj
launch:
  scenario: ../params/scenarios/fault_free.yaml
  mode: lockstep
  supervisor: {sensor_threshold: 0.02, actuator_threshold: 1.0e-5, persistence_s: 2.0}
  fault_injector:
    topics: [/tank1/level, /tank2/level, /tank3/level, /pump1/command, /pump2/command]
    faults: ../params/faults/thesis_sensor.yaml
