# The centralized suite for the two-namespace impairment test (nodes/tests/impairment.rs):
# clock, tanks, pumps and coordinator1 in one network namespace, mcu and supervisor in
# the other, one process per node, realtime.
launch:
  scenario: impairment_scenario.yaml
  mode: realtime
