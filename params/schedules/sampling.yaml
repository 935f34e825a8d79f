# The sampling-based scheduler of Fig. 3.8 and (6.3): every sample is delivered in its
# own arithmetic unit. Flat network: each level sensor sends straight to the MCU in one
# 1 ms slot, in priority order, then the MCU broadcasts the command.
schedule:
  t_slot: 0.001
  architecture: flat            # flat (Fig. 3.8) | hierarchical (Figs. 3.2-3.3)
  priority: [tank1, tank2, tank3]
  scheduler:
    layout: thesis              # thesis: x_s as printed in (6.3) | minimal: rows some output reads
    delays: []
    losses: []
