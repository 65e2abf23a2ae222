# quad tune mlnn: trial 21 of 40, objective -32.8527 (configured setting: -31.6182)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of mlnn; flights flown by ekf at its configured setting
# cases A, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective -32.6668 with them, -32.8527 with the configured weights reused
mlnn:
  ros__parameters:
    observer_poles: [5.905952382619825, 5.905952382619825, 3.159927295958208, 2.741931068565587,
      2.741931068565587, 0.837268025426085]
    rate_scale: 0.0001465113296036876
    e_modification: 0.04879740935240636
    max_weight_drift: 3.2716056175326074
    weights: mlnn-A.weights.json
