# One injection of each kind on the proxied topics of kinds_launch.yaml, windows inside a
# 300-period run (7200 slots); test_injection.py checks each against the raw topic.
faults:
  - {name: b, topic: /tank1/level, channel: tank1.sensor, kind: bias, magnitude: 0.05, start_slot: 2400, end_slot: 4800}
  - {name: p, topic: /tank2/level, kind: drop_pattern, pattern: [1, 0, 0, 1], start_slot: 1200, end_slot: 2400}
  - {name: s, topic: /tank3/level, kind: stuck, start_slot: 3000, end_slot: 3600}
  - {name: d, topic: /tank2/level, channel: tank2.sensor, kind: drift, magnitude: 0.02, start_slot: 4800, end_slot: 6000}
  - {name: n, topic: /tank3/level, kind: noise, magnitude: 0.01, start_slot: 4800, end_slot: 5400}
  - {name: l, topic: /pump1/command, kind: loss_of_effectiveness, magnitude: 0.5, start_slot: 1200, end_slot: 3600}
  - {name: x, topic: /pump2/command, kind: scale, magnitude: 0.9, start_slot: 1200, end_slot: 2400}
  - {name: dup, topic: /pump2/command, kind: duplicate, start_slot: 3600, end_slot: 4800}
  - {name: dl, topic: /tank1/level, kind: delay, magnitude: 2, start_slot: 6000, end_slot: 6600}
  - {name: r, topic: /tank3/level, kind: reorder, start_slot: 6000, end_slot: 6480}
  - {name: drop, topic: /tank2/level, kind: drop, magnitude: 0.5, start_slot: 6000, end_slot: 7200}
