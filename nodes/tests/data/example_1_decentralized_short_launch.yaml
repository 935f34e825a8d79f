launch:
  scenario: example_1_decentralized_short.yaml
  mode: lockstep
