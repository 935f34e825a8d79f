# A short suite whose clock gives up after 11 s (its "still waiting" line comes after
# 10 s): tests/restart.rs runs its clock alone, so its peers never appear (as when their
# participants deadlock at start-up, or are never found).
launch:
  scenario: decentralized_short.yaml
  mode: lockstep
  ready_timeout_s: 11
