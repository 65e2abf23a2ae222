# quad tune shlnn: trial 26 of 40, objective -30.2091 (configured setting: -26.5269)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of shlnn; flights flown by ekf at its configured setting
# cases C, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective -30.2297 with them, -30.2091 with the configured weights reused
shlnn:
  ros__parameters:
    observer_poles: [7.181457154047776, 7.181457154047776, 14.195056193820783, 3.739544189435832,
      3.739544189435832, 2.086385388853751]
    rate_scale: 0.006529391363229273
    e_modification: 0.4536809777580217
    max_weight_drift: 7.7772524409161194
    weights: shlnn-C.weights.json
