# An N-tank chain (src/plant/chain.rs): the three-tank of Section 3.3 generalised, for scale
# studies. Tank k drains into tank k+1 through a pipe, the last tank into the reservoir;
# pumps feed the tanks named in `pumps`. SI units, time in seconds. Every field but `tanks`
# may be left out: the defaults are the values below (for this N), from Section 6.1, except
# `faults`, which left out means no fault channels.
# `wncs model --params params/plants/tank_chain.yaml`
plant:
  kind: tank_chain
  tanks: 9223372036854775807                              # N >= 1: tank1 .. tank6, in chain order
  cross_section: 0.0154                 # S (m^2), every tank
  pipe_cross_section: 5.0e-5            # s_n, every pipe and the drain (m^2)
  pipe_coefficients: [0.399, 0.520]     # a of pipe k -> k+1, cycled along the chain (a1, a3)
  drain_coefficient: 0.799              # a of the last tank's drain (a2)
  g: 9.81                               # (m/s^2)
  levels: [0.30, 0.20]                  # x* of the first and the last tank (m), evenly spaced
                                        # between; must fall along the chain to a level > 0
  pumps: [tank1, tank6]                 # default: both ends
  base_cycle: 0.007                     # T_base (s); default (N + 1) x 1 ms, the shortest a
                                        # flat TDMA network of 1 ms slots serves
  multiples: [1, 2, 3]                  # T_cyc,k = l_k T_base, l cycled: theta = 6 units
  faults:                               # left out: no fault channels
    sensor: {gain: 2.5}                 # F_f of every level sensor: channels tank{k}.sensor
