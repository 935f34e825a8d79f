launch:
  scenario: relinearise_short.yaml
  mode: lockstep
