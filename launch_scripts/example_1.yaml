# Example 1 (params/scenarios/example_1_centralized.yaml) over DDS: a `subsystem` node per
# sub-system of the `coupled_lti` plant params/plants/example_1.yaml (s1, s2, s3: each
# advanced exactly per slot, its samples on /<name>/output, its state to its neighbours on
# /<name>/coupling, its inputs on /<name>/input), the coordinator, the MCU (the PI on s1,
# the step profile of s2, the fault-augmented Krein estimator), the supervisor and the TDMA
# clock. The decentralized suite: scenario params/scenarios/example_1_decentralized.yaml.
# Run: wncs launch launch_scripts/example_1.yaml [--mode realtime] [--periods N] [--out DIR]
#      [--composed] [--intra-process]
launch:
  scenario: ../params/scenarios/example_1_centralized.yaml   # relative to this file (144 s of plant time)
  mode: lockstep
  supervisor:
    sensor_threshold: 0.05      # the channels' own units: alarm when an estimate stays beyond
    actuator_threshold: 0.1
    persistence_s: 2.0          # s of plant time
