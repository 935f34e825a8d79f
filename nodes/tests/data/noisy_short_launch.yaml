launch:
  scenario: noisy_short.yaml
  mode: lockstep
