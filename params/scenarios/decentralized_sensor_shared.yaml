# Section 6.3.2, Theorem 2 (sensor faults (6.1), not simultaneous (6.9)): decentralized fault estimation with shared residuals,
# the sampling-based schedule (6.7). Paths are relative to this file.
# Run: wncs design --scenario params/scenarios/decentralized_sensor_shared.yaml --json
# and the closed loop with these gains (or --printed-gains): wncs simulate --scenario params/scenarios/decentralized_sensor_shared.yaml --out out/sensor_shared
# method: reformulated (ours, reading 9; verified by the exact l2 gain) | literal (the printed
# LMIs, infeasible: reports feasp's t_min and gains) | printed (the thesis's gains, evaluated).
design:
  plant: ../plants/three_tank.yaml
  schedule: ../schedules/sampling.yaml
  residuals: shared
  method: reformulated
  gamma: null                   # null: minimise gamma; a number: fixed gamma
  spectral_radius: null         # bound on rho of the error monodromy (reading 10)
  region: {alpha: 0.0, tau: 1.0} # literal only: D(alpha, tau) of (5.24)/(5.27)
# The closed loop (Section 6.3): one control station per tank, each with its own sensor, its
# observer (gains from the design section above) and, for tanks 1-2, its PI loop.
scenario:
  plant: ../plants/three_tank.yaml
  schedule: ../schedules/sampling.yaml
  periods: 20000                    # 480 s of plant time (T_period = 24 ms)
  plant_model: nonlinear            # nonlinear (Torricelli) | linear (the model (3.17))
  warmup_s: 20                      # excluded from the fault-free statistics
  controller: {kp: 5.0e-4, ki: 0.5e-4, integral: per_second}
  estimator: observer               # the decentralized observer (5.2)/(5.11)
  observer: {relinearise: null}     # m, e.g. 0.005: every CS re-linearises its model at the levels it
                                    # estimates when they move this far (null: one model, as in the thesis)
  noise: {seed: 1, process_std: 0.0, measurement_std: 0.0}
  faults:                           # (6.9): the faults of (6.1), one at a time; this file runs f_s1
    - {channel: tank1.sensor, value: 0.07, start_period: 8969, end_period: 13470}
