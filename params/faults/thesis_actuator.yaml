# The pump faults of (6.12) as topic-level injections on the pump command topics: an
# actuator bias of -0.2 u1max and -0.3 u2max (m^3/s; u_max of Section 6.1: 1.2417e-4 and
# 1.2188e-4 m^3/s), in slot time (24 slots per period: period k starts at slot 24 k).
faults:
  - {name: fa1, topic: /pump1/command, channel: tank1.actuator, kind: bias, magnitude: -2.4834e-5, start_slot: 215256, end_slot: 323304}
  - {name: fa2, topic: /pump2/command, channel: tank2.actuator, kind: bias, magnitude: -3.6564e-5, start_slot: 244056, end_slot: 352104}
