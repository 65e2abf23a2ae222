# quad tune shlnn: trial 29 of 40, objective 3.61449 (configured setting: 4.76643)
# objective: mean over flights of the 3D tracking RMSE (m), shlnn feeding the controller; a flight that did not complete counts 100 m
# cases C, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective 3.59877 with them, 3.61449 with the configured weights reused
shlnn:
  ros__parameters:
    observer_poles: [13.762812257581013, 13.762812257581013, 24.298842019725544, 4.489838373675378,
      4.489838373675378, 7.540560640473097]
    rate_scale: 0.00426352587048783
    e_modification: 0.27173569474472736
    max_weight_drift: 4.97338448247811
    weights: shlnn-C.weights.json
