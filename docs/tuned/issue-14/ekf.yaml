# quad tune ekf: trial 24 of 30, objective -52.3332 (configured setting: -49.414)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of ekf; flights flown by ekf_feed at its configured setting
# cases A,B,C, tuning seeds [2000001, 2000002], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
ekf:
  ros__parameters:
    process_noise_accel: [0.06955115081227534, 0.06955115081227534, 0.04764997520922187,
      0.06897850689301321, 0.06897850689301321, 7.444790191228839]
    process_noise_pos: [6.873169557054751e-10, 6.873169557054751e-10, 6.873169557054751e-10,
      6.873169557054751e-10, 6.873169557054751e-10, 6.873169557054751e-10]
