# A short suite whose clock gives up after 2 s: tests/restart.rs runs its clock alone, so
# its peers never appear (as when their participants deadlock at start-up).
launch:
  scenario: decentralized_short.yaml
  mode: lockstep
  ready_timeout_s: 2
