# A fault-free run of 6250 periods (150 s) with the injector on tank 2's level: the
# live-injection test sets a +5 cm bias for 120 s from rclpy during the start delay.
launch:
  scenario: ../../../params/scenarios/fault_free.yaml
  mode: lockstep
  periods: 6250
  supervisor: {sensor_threshold: 0.02, actuator_threshold: 1.0e-5, persistence_s: 2.0}
  fault_injector:
    topics: [/tank2/level]
