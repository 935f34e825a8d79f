launch:
  scenario: decentralized_short.yaml
  mode: lockstep
