# quad tune shlnn: trial 32 of 40, objective -32.4901 (configured setting: -31.4033)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of shlnn; flights flown by ekf at its configured setting
# cases A, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective -32.3954 with them, -32.4901 with the configured weights reused
shlnn:
  ros__parameters:
    observer_poles: [8.450449347606927, 8.450449347606927, 1.1246040585451458, 2.2480852301456826,
      2.2480852301456826, 0.7534688295551377]
    rate_scale: 3.857947348637699e-05
    e_modification: 0.012067860153020476
    max_weight_drift: 2.6122578720090885
    weights: shlnn-A.weights.json
