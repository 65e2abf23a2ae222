# quad tune ekf: trial 32 of 40, objective -51.8895 (configured setting: -49.931)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of ekf; flights flown by ekf_feed at its configured setting
# cases B, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
ekf:
  ros__parameters:
    process_noise_accel: [0.10932054303341628, 0.10932054303341628, 0.05883635788109652,
      0.2940340779959553, 0.2940340779959553, 29.126620276273584]
    process_noise_pos: [2.1363975326470874e-08, 2.1363975326470874e-08, 2.1363975326470874e-08,
      2.1363975326470874e-08, 2.1363975326470874e-08, 2.1363975326470874e-08]
