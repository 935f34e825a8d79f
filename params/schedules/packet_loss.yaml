# The packet-loss scheduler of Fig. 6.11 and (6.5): tank 1's sample at unit 1 (8 ms) is
# lost. (6.5) sets D_sy(1) = 0; the text says "y1(kT_period + 2 T_cyc,1)", which would be
# unit 3 (16 ms): we follow the matrix. loss_form: empty_output removes the row from y_s
# (reading 6: a time update only); zero_row keeps it as printed, which makes Theta(k,1)
# of Algorithm 1 singular.
schedule:
  t_slot: 0.001
  architecture: flat
  priority: [tank1, tank2, tank3]
  scheduler:
    layout: thesis
    loss_form: empty_output
    losses:
      - {subsystem: tank1, unit: 1}
