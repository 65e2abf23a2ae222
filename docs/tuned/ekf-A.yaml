# quad tune ekf: trial 30 of 40, objective -50.8835 (configured setting: -50.0877)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of ekf; flights flown by ekf_feed at its configured setting
# cases A, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
ekf:
  ros__parameters:
    process_noise_accel: [0.13315906970946298, 0.13315906970946298, 0.5031010535160854,
      0.8523480584691492, 0.8523480584691492, 1.0169644008647487]
    process_noise_pos: [1.5352308980586988e-08, 1.5352308980586988e-08, 1.5352308980586988e-08,
      1.5352308980586988e-08, 1.5352308980586988e-08, 1.5352308980586988e-08]
