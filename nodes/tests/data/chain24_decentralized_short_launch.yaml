launch:
  scenario: chain24_decentralized_short.yaml
  mode: lockstep
