# The centralized fault estimator on the six-tank chain of params/plants/tank_chain.yaml (the
# scale study's plant, src/plant/chain.rs): pumps on tanks 1 and 6 hold their levels of the
# operating point, the tanks between settle where their in- and outflows balance. Sensor
# faults on a pumped tank and on one in the middle. Paths are relative to this file.
# Run: wncs simulate --scenario params/scenarios/tank_chain.yaml --out out/chain
# Over DDS: wncs-node launch launch_scripts/tank_chain.yaml
scenario:
  plant: ../plants/tank_chain.yaml
  periods: 8000                     # 336 s of plant time (T_period = 6 T_base = 42 ms)
  plant_model: nonlinear
  # The tanks start at the operating point x* (levels evenly from 0.30 to 0.20 m), which is
  # not an equilibrium of the tanks without a pump: they settle within the warm-up.
  warmup_s: 60
  controller: {kp: 5.0e-4, ki: 0.5e-4, integral: per_second}
  estimator: krein_augmented
  krein:
    gamma: 1.0
    horizon: reset_per_period
  krein_augmented:
    gamma: 300.0
    horizon: continuous
    fault_weight: 0.1
  noise: {seed: 1, process_std: 0.0, measurement_std: 0.0}
  faults:                           # periods inclusive
    - {channel: tank1.sensor, value: 0.05, start_period: 3000, end_period: 5000}
    - {channel: tank4.sensor, value: -0.04, start_period: 4000, end_period: 6500}
