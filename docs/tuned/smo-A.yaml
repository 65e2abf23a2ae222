# quad tune smo: trial 0 of 40, objective -34.1491 (configured setting: -34.1491)
# objective: mean over flights of the sum over x, y, z, phi, theta, psi of ln MSE of smo; flights flown by ekf at its configured setting
# cases A, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
smo:
  ros__parameters:
    l1: [10.0, 10.0, 10.0, 2.0, 2.0, 2.0]
    l2: [25.0, 25.0, 25.0, 1.0, 1.0, 1.0]
    k1: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
    k2: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
