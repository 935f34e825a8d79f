# The demo (`wncs demo`, the README's main job): the centralized three-tank of Section 6.2
# over DDS, with the sensor faults of (6.1) at their magnitudes and in their order, on a
# time axis compressed 2x from the first onset (which moves to 24 s), and thesis-like
# noise, so the whole run is 120 s of plant time. Paths are relative to this file.
# In process: wncs simulate --scenario params/scenarios/demo.yaml --out out/demo-sim
scenario:
  plant: ../plants/three_tank.yaml
  schedule: ../schedules/sampling.yaml
  periods: 5000                     # 120 s of plant time (T_period = 24 ms)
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
    relinearise: 0.005              # m: re-linearise at the estimated levels when they move this
                                    # far (docs/method.md); null: one model, as the thesis
  noise: {seed: 1, process_std: 1.0e-4, measurement_std: 5.0e-4}   # m/sqrt(s), m
  faults:                           # (6.1) with t' = 24 s + (t - 215.3 s) / 2, periods inclusive
    - {channel: tank1.sensor, value: 0.07, start_period: 1000, end_period: 3250}
    - {channel: tank2.sensor, value: 0.05, start_period: 1600, end_period: 3850}
    - {channel: tank3.sensor, value: -0.05, start_period: 2350, end_period: 4300}
