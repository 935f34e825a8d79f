# The centralized suite on a three-tank that is not ours: no tank or pump nodes; the bridge
# `external_plant` samples the rig's level topics at the TDMA instants (a reading older than
# its sub-system's T_cyc is a lost sample), the coordinator, MCU and supervisor run as ever,
# and the PI's pump commands go out on the rig's pump topics. Realtime only.
# Run: wncs launch launch_scripts/external_three_tank.yaml [--periods N] [--out DIR]
launch:
  scenario: ../params/scenarios/external_three_tank.yaml   # relative to this file
  mode: realtime
  supervisor:
    sensor_threshold: 0.02      # m
    actuator_threshold: 1.0e-5  # m^3/s
    persistence_s: 2.0          # s
  plant:
    external:
      outputs:                  # model = scale * value + offset
        - {subsystem: tank1, topic: /plant/tank1/level, type: std_msgs/msg/Float64}
        - {subsystem: tank2, topic: /plant/tank2/level, type: std_msgs/msg/Float64}
        - {subsystem: tank3, topic: /plant/tank3/level, type: std_msgs/msg/Float64}
      inputs:                   # value = scale * u + offset
        - {subsystem: tank1, topic: /plant/pump1, type: std_msgs/msg/Float64}
        - {subsystem: tank2, topic: /plant/pump2, type: std_msgs/msg/Float64}
