# quad tune mlnn: trial 21 of 40, objective 3.33466 (configured setting: 100)
# objective: mean over flights of the 3D tracking RMSE (m), mlnn feeding the controller; a flight that did not complete counts 100 m
# cases B, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective 3.32154 with them, 3.33466 with the configured weights reused
mlnn:
  ros__parameters:
    observer_poles: [4.112887931688438, 4.112887931688438, 16.62560393332705, 7.166747718224864,
      7.166747718224864, 1.8331434487098353]
    rate_scale: 0.00024676078621625833
    e_modification: 0.2923732162458971
    max_weight_drift: 1.1686396242110295
    weights: mlnn-B.weights.json
