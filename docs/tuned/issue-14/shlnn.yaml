# quad tune shlnn: trial 24 of 30, objective -29.6634 (configured setting: -28.2117)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of shlnn; flights flown by ekf at its configured setting
# cases A,B,C, tuning seeds [2000001, 2000002], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
shlnn:
  ros__parameters:
    observer_poles: [8.488769707883067, 8.488769707883067, 8.488769707883067, 2.883260338602721,
      2.883260338602721, 2.883260338602721]
    rate_scale: 0.0026528694008282725
    e_modification: 0.5005809779008064
    max_weight_drift: 1.073180154759563
