# The decentralized fault estimator (Theorem 2, shared residuals) on a chain of 24 tanks:
# the structured design (P(j) block diagonal along the tanks, so that clarabel's chordal
# decomposition splits the LMIs into cliques of neighbouring tanks), gamma minimised and
# verified by the exact l2 gain; then the closed loop with one sensor fault in the middle
# of the chain. Paths are relative to this file.
# Design: wncs design --scenario params/scenarios/tank_chain_decentralized.yaml --verbose
# (about 30 s here, 6 solves: one progress line per solve of the gamma search)
# Closed loop: wncs simulate --scenario params/scenarios/tank_chain_decentralized.yaml --out out/chain24
design:
  plant: ../plants/tank_chain_24.yaml
  residuals: shared
  method: structured
  lyapunov: block_diagonal      # block_diagonal | coupled (also the blocks of coupled tanks)
  gamma: null                   # null: minimise gamma; a number: fixed gamma
scenario:
  plant: ../plants/tank_chain_24.yaml
  periods: 6000                 # T_period = 6 T_base = 150 ms: 900 s of plant time
  plant_model: nonlinear
  warmup_s: 120
  controller: {kp: 5.0e-4, ki: 0.5e-4, integral: per_second}
  estimator: observer
  observer: {relinearise: null}
  noise: {seed: 1, process_std: 0.0, measurement_std: 0.0}
  faults:                       # periods inclusive
    - {channel: tank12.sensor, value: 0.05, start_period: 2000, end_period: 5000}
