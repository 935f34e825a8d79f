# Beyond the thesis: the sampling-based scheduler (6.3) with 5 % random Bernoulli loss on every
# sensor packet; a missing sample is treated by reading 6 for that step only;
# the sensor faults of (6.1), Pi_0 = I and the initial estimate (6.2). Paths are relative to this
# file. Run: wncs simulate --scenario params/scenarios/centralized_random_loss.yaml --out out/random_loss
scenario:
  plant: ../plants/three_tank.yaml
  schedule: ../schedules/sampling.yaml
  periods: 20000                    # 480 s of plant time (T_period = 24 ms)
  plant_model: nonlinear            # nonlinear (Torricelli) | linear (the model (3.17))
  # The tanks start at the equilibrium of the set points (x3 about 0.2371 m) and so does the
  # estimate. The thesis's (6.2) starts the estimate at [0.02, 0.03, 0.03] m, the levels of
  # nearly empty tanks: set both `initial_levels` and `estimator_initial_levels` to that to
  # see the filling transient. (6.2) with the tanks at the equilibrium is a 28 cm initial
  # error that a bias and a level change share; it decays only with the 360 s mode.
  warmup_s: 20                      # excluded from the fault-free statistics
  controller: {kp: 5.0e-4, ki: 0.5e-4, integral: per_second}
  estimator: krein_augmented        # krein | krein_augmented (or --estimator on the CLI)
  krein:                            # Algorithm 1 as written
    gamma: 1.0
    horizon: reset_per_period       # continuous | reset_per_period (reading 7)
    pi0: 1.0
  krein_augmented:                  # the fault as a state (reading 8)
    gamma: 300.0                    # above the infinite-horizon gamma (about 250): P converges
    horizon: continuous
    pi0: 1.0
    pi0_fault: 1.0
    fault_weight: 0.1               # W_f: weight of the fault increment
    fault_leak: 1.0                 # rho: 1 = integrator
    process_weight: 1.0             # sigma_d, sigma_v: sizes of d and v the estimator assumes
    measurement_weight: 1.0         # (1, 1 as in the thesis)
    relinearise: null               # m, e.g. 0.005: re-linearise at the estimated levels when they
                                    # move this far (docs/method.md); null: one model, as the thesis
  noise: {seed: 1, process_std: 0.0, measurement_std: 0.0}
  random_loss: {probability: 0.05, seed: 7}
  faults:                           # (6.1), periods inclusive
    - {channel: tank1.sensor, value: 0.07, start_period: 8969, end_period: 13470}
    - {channel: tank2.sensor, value: 0.05, start_period: 10169, end_period: 14670}
    - {channel: tank3.sensor, value: -0.05, start_period: 11670, end_period: 15570}
