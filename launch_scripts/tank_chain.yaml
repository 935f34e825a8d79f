# The six-tank chain over DDS (params/scenarios/tank_chain.yaml): tanks 1..6, pumps on tanks
# 1 and 6, coordinator, MCU (PI loops + fault-augmented Krein estimator), supervisor and the
# TDMA clock. The suite's size follows the plant file's `tanks`.
# Run: wncs-node launch launch_scripts/tank_chain.yaml [--mode realtime] [--periods N] [--out DIR]
#      [--composed] [--intra-process]
launch:
  scenario: ../params/scenarios/tank_chain.yaml   # relative to this file (336 s of plant time)
  mode: lockstep
  supervisor:
    sensor_threshold: 0.02      # m
    actuator_threshold: 1.0e-5  # m^3/s
    persistence_s: 2.0          # s of plant time
