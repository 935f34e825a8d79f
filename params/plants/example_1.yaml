# A general coupled plant (3.6) with the rates of Example 1 / Fig. 3.3:
# T_cyc = 2, 3, 6 T_cyc,min with T_cyc,min = 4 ms, every sub-system coupled to the others.
# Matrices are row-major lists of rows, SI units. Two fault channels: a sensor fault on s1
# (F_f only) and an actuator fault on s2 (E_f = B_2: a bias on its input).
plant:
  kind: coupled_lti
  subsystems:
    - name: s1
      t_cyc: 0.008
      a: [[-1.0, 0.2], [0.0, -0.5]]   # A_11
      b: [[1.0], [0.0]]               # B_1
      c: [[1.0, 0.0]]                 # C_1
      bd: [[1.0], [0.0]]              # B_d,1
      ef: [[0.0], [0.0]]              # E_f,1
      ff: [[1.0]]                     # F_f,1: a sensor fault
      fault_channels: [s1.sensor]
    - name: s2
      t_cyc: 0.012
      a: [[-0.8]]
      b: [[0.5]]
      c: [[1.0]]
      bd: [[1.0]]
      ef: [[0.5]]                     # E_f,2 = B_2: an actuator fault
      ff: [[0.0]]
      fault_channels: [s2.actuator]
    - name: s3
      t_cyc: 0.024
      a: [[-0.3]]
      c: [[1.0]]
      bd: [[1.0]]
  couplings:
    - {to: s1, from: s2, a: [[0.1], [0.0]]}   # A_12
    - {to: s1, from: s3, a: [[0.05], [0.02]]} # A_13
    - {to: s2, from: s1, a: [[0.1, 0.0]]}     # A_21
    - {to: s2, from: s3, a: [[0.2]]}          # A_23
    - {to: s3, from: s1, a: [[0.1, 0.1]]}     # A_31
    - {to: s3, from: s2, a: [[0.1]]}          # A_32
