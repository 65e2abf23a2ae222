# quad tune ekf: trial 38 of 40, objective -54.8249 (configured setting: -49.9034)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of ekf; flights flown by ekf_feed at its configured setting
# cases C, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
ekf:
  ros__parameters:
    process_noise_accel: [0.009957450036925143, 0.009957450036925143, 0.008161396628298184,
      0.07763561448060587, 0.07763561448060587, 0.10472190245496787]
    process_noise_pos: [3.28810878570173e-09, 3.28810878570173e-09, 3.28810878570173e-09,
      3.28810878570173e-09, 3.28810878570173e-09, 3.28810878570173e-09]
