# quad tune mlnn: trial 37 of 40, objective -29.8602 (configured setting: -22.8728)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of mlnn; flights flown by ekf at its configured setting
# cases C, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective -30.0145 with them, -29.8602 with the configured weights reused
mlnn:
  ros__parameters:
    observer_poles: [6.187828245694934, 6.187828245694934, 18.241549361969255, 2.8545757592492764,
      2.8545757592492764, 5.977929510144286]
    rate_scale: 0.00640447253098322
    e_modification: 0.08348170542447642
    max_weight_drift: 5.319642649438529
    weights: mlnn-C.weights.json
