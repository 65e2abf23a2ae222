# quad tune mlnn: trial 31 of 40, objective 3.43209 (configured setting: 4.78199)
# objective: mean over flights of the 3D tracking RMSE (m), mlnn feeding the controller; a flight that did not complete counts 100 m
# cases C, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective 28.9262 with them, 3.43209 with the configured weights reused
mlnn:
  ros__parameters:
    observer_poles: [11.737675347169384, 11.737675347169384, 29.809961216965995, 17.748029311655337,
      17.748029311655337, 21.2339829611658]
    rate_scale: 0.004237463826573522
    e_modification: 0.0005883329986020366
    max_weight_drift: 9.403732543403489
    weights: mlnn-C.weights.json
