# quad tune mlnn: trial 37 of 40, objective -30.1313 (configured setting: -24.7499)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of mlnn; flights flown by ekf at its configured setting
# cases B, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective -30.1268 with them, -30.1313 with the configured weights reused
mlnn:
  ros__parameters:
    observer_poles: [7.896619928041776, 7.896619928041776, 16.29364796981387, 4.417432615456466,
      4.417432615456466, 2.696040481342565]
    rate_scale: 0.0056974067508504716
    e_modification: 0.018121224325357017
    max_weight_drift: 3.4724956954357413
    weights: mlnn-B.weights.json
