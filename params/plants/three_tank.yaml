# The three-tank benchmark of Section 3.3 with the parameters of Section 6.1.
# SI units, time in seconds. `wncs model --params params/plants/three_tank.yaml`
plant:
  kind: three_tank
  cross_section: 0.0154                 # S (m^2)
  pipe_cross_section: 5.0e-5            # s_n = s13 = s32 = s20 (m^2)
  outflow_coefficients: [0.399, 0.799, 0.520]   # a1, a2, a3
  g: 9.81                               # (m/s^2)
  operating_point: [0.30, 0.20, 0.25]   # x0 (m); tanks 1 and 2 are also the PI set points
  # operating_point reproduces the scalars of Section 6.1. x0 is not an equilibrium of
  # the Torricelli model (tank 3 settles near 0.237 m), so the model carries the Taylor
  # constant f(x0, u0) (about -3.9e-4 m/s on tank 3) as a known input; `equilibrium`
  # linearises at the true equilibrium instead (DESIGN.md section 8, reading 2).
  linearise_at: operating_point         # operating_point | equilibrium
  pump_max: [1.2417e-4, 1.2188e-4]      # u1max, u2max (m^3/s)
  t_cyc: [0.008, 0.012, 0.024]          # T_cyc,1..3 (s)
  faults:
    sensor: {gain: 2.5}                 # F_f,i of Section 6.2.1: f = [fs1, fs2, fs3]
