# The delay scheduler of Fig. 6.7 and (6.4): tank 3's level sampled at unit 0 is sent one
# unit late, in unit 1 (C_sy(1) reads it from x_s; D_sy(0) drops it).
# delayed_fault: current_fault is reading 5 of DESIGN.md section 8 (the fault is constant
# within a period, so the buffered y3 sent in unit 1 carries f3); `literal` keeps (3.26)
# as printed, where f3 is never estimated.
schedule:
  t_slot: 0.001
  architecture: flat
  priority: [tank1, tank2, tank3]
  scheduler:
    layout: thesis
    delayed_fault: current_fault
    delays:
      - {subsystem: tank3, unit: 0, tau: 1}
