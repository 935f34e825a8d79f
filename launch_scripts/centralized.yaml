# The centralized three-tank of Section 6.2 over DDS: tanks, pumps, coordinator, MCU
# (PI + fault-augmented Krein estimator), supervisor and the TDMA clock.
# Run: wncs launch launch_scripts/centralized.yaml [--mode realtime] [--periods N] [--out DIR] [--composed]
#      [--intra-process]
launch:
  scenario: ../params/scenarios/centralized_sampling.yaml   # relative to this file (480 s of plant time)
  mode: lockstep            # lockstep (deterministic, faster than real time) | realtime (1 ms wall-clock slots)
  composed: false           # true: every node in one process on one DDS participant
  intra_process: false      # true (with composed): the nodes hand messages over in memory
  supervisor:
    sensor_threshold: 0.02      # m: alarm when a sensor fault estimate stays beyond this
    actuator_threshold: 1.0e-5  # m^3/s
    persistence_s: 2.0          # s of plant time beyond (or back within) before raise (clear)
