# quad tune shlnn: trial 14 of 40, objective 2.29081 (configured setting: 4.56486)
# objective: mean over flights of the 3D tracking RMSE (m), shlnn feeding the controller; a flight that did not complete counts 100 m
# cases B, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective 2.81357 with them, 2.29081 with the configured weights reused
shlnn:
  ros__parameters:
    observer_poles: [11.52610635481578, 11.52610635481578, 2.051068727757232, 27.39383749889003,
      27.39383749889003, 4.084545152112503]
    rate_scale: 0.003338019118986317
    e_modification: 0.0009048865472609577
    max_weight_drift: 0.09000720959531118
    weights: shlnn-B.weights.json
