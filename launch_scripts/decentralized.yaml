# The decentralized three-tank of Section 6.3 over DDS: tanks, pumps, one control station per
# tank (cs1..3: its own sensor, its observer with shared residuals (5.11), and for tanks 1-2
# its PI loop; the stations exchange their states on /cs{i}/state), supervisor and the TDMA
# clock. No coordinator, no MCU.
# The scenario's `design:` section (method: reformulated) solves the LMI design when the
# scenario loads, once per process: composed (the default here) solves it twice (the
# launcher, which reads the file, and its one child); one process per node
# (`composed: false`) in every process (about a minute of start-up on 2 cores). `method: printed` (the thesis's gains) needs no solve.
# Run: wncs launch launch_scripts/decentralized.yaml [--mode realtime] [--periods N] [--out DIR] [--composed]
#      [--intra-process]
launch:
  scenario: ../params/scenarios/decentralized_sensor_shared.yaml   # relative to this file (480 s of plant time)
  mode: lockstep            # lockstep (deterministic, faster than real time) | realtime (1 ms wall-clock slots)
  composed: true            # every node in one process (false: one process per node)
  intra_process: false      # true: the composed nodes hand messages over in memory (13x faster lockstep)
  supervisor:
    sensor_threshold: 0.02      # m: alarm when a sensor fault estimate stays beyond this
    actuator_threshold: 1.0e-5  # m^3/s
    persistence_s: 2.0          # s of plant time beyond (or back within) before raise (clear)
