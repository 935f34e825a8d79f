# The sensor faults of (6.1) as topic-level injections on the level topics (biases in m),
# in slot time (T_slot = 1 ms, 24 slots per period): period k starts at slot 24 k.
# Use with a launch file's `fault_injector:` block and a scenario without `faults:`.
faults:
  - {name: f1, topic: /tank1/level, channel: tank1.sensor, kind: bias, magnitude: 0.07, start_slot: 215256, end_slot: 323304}
  - {name: f2, topic: /tank2/level, channel: tank2.sensor, kind: bias, magnitude: 0.05, start_slot: 244056, end_slot: 352104}
  - {name: f3, topic: /tank3/level, channel: tank3.sensor, kind: bias, magnitude: -0.05, start_slot: 280080, end_slot: 373704}
