# Section 6.3.3, Theorem 1 (pump faults (6.12)): decentralized fault estimation with non_shared residuals,
# the sampling-based schedule (6.7). Paths are relative to this file.
# Run: wncs design --scenario params/scenarios/decentralized_actuator_nonshared.yaml --json
# method: reformulated (ours, reading 9; verified by the exact l2 gain) | literal (the printed
# LMIs, infeasible: reports feasp's t_min and gains) | printed (the thesis's gains, evaluated).
design:
  plant: ../plants/three_tank_actuator.yaml
  schedule: ../schedules/sampling.yaml
  residuals: non_shared
  method: reformulated
  gamma: null                   # null: minimise gamma; a number: fixed gamma
  spectral_radius: null         # bound on rho of the error monodromy (reading 10)
  region: {alpha: 0.0, tau: 1.0} # literal only: D(alpha, tau) of (5.24)/(5.27)
