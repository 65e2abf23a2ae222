# quad tune mlnn: trial 16 of 40, objective 0.827781 (configured setting: 1.09217)
# objective: mean over flights of the 3D tracking RMSE (m), mlnn feeding the controller; a flight that did not complete counts 100 m
# cases A, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective 0.868278 with them, 0.827781 with the configured weights reused
mlnn:
  ros__parameters:
    observer_poles: [12.628068947651103, 12.628068947651103, 2.894413409720964, 25.383887715780585,
      25.383887715780585, 3.217186289871422]
    rate_scale: 0.0005927989048190845
    e_modification: 0.000677090641455347
    max_weight_drift: 0.05027810150679519
    weights: mlnn-A.weights.json
