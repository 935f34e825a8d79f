# The three-tank linearised at the equilibrium of the Torricelli model: tanks 1 and 2 at
# the set points 0.30 m and 0.20 m, tank 3 at (a1^2 x1 + a3^2 x2) / (a1^2 + a3^2), about
# 0.2371 m. The Taylor constant of the linearisation is then zero.
plant:
  kind: three_tank
  operating_point: [0.30, 0.20, 0.25]
  linearise_at: equilibrium
  faults:
    sensor: {gain: 2.5}
