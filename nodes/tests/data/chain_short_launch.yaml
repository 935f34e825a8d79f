launch:
  scenario: chain_short.yaml
  mode: lockstep
