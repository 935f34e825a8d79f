# The estimators of Section 6.2 on a three-tank that is not ours (launch_scripts/external_three_tank.yaml):
# the plant file is the model of the user's rig, the estimator and the PI as in
# centralized_sampling.yaml. Nothing is simulated: `noise` and `random_loss` do not apply, and
# `faults`, if given, state what the user does to the rig (the ground truth the summary scores
# against, `"ground_truth": "stated"`). Paths are relative to this file.
scenario:
  plant: ../plants/three_tank.yaml
  schedule: ../schedules/sampling.yaml
  periods: 2600                     # 62.4 s (T_period = 24 ms)
  warmup_s: 10
  controller: {kp: 5.0e-4, ki: 0.5e-4, integral: per_second}
  estimator: krein_augmented
  krein_augmented: {gamma: 300.0, horizon: continuous, fault_weight: 0.1}
  faults: []
