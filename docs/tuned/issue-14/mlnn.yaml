# quad tune mlnn: trial 3 of 30, objective -28.9032 (configured setting: -26.3563)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of mlnn; flights flown by ekf at its configured setting
# cases A,B,C, tuning seeds [2000001, 2000002], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
mlnn:
  ros__parameters:
    observer_poles: [12.787241600625915, 12.787241600625915, 12.787241600625915, 4.359384414758621,
      4.359384414758621, 4.359384414758621]
    rate_scale: 0.001871450068624067
    e_modification: 4.246031301768208
    max_weight_drift: 0.07652618957932138
