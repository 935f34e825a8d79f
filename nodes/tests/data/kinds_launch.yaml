launch:
  scenario: noisy_short.yaml
  mode: lockstep
  fault_injector:
    topics: [/tank1/level, /tank2/level, /tank3/level, /pump1/command, /pump2/command]
    faults: kinds_faults.yaml
