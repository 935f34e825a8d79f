launch:
  scenario: example_1_short.yaml
  mode: lockstep
