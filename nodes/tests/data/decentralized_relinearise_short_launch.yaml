launch:
  scenario: decentralized_relinearise_short.yaml
  mode: lockstep
