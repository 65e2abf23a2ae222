# quad tune shlnn: trial 1 of 40, objective 0.701542 (configured setting: 34.4961)
# objective: mean over flights of the 3D tracking RMSE (m), shlnn feeding the controller; a flight that did not complete counts 100 m
# cases A, tuning seeds [2000001, 2000002, 2000003], 20 s flights, optuna 5.1.0 TPESampler(seed=0), batches of 4
# weights retrained at this setting (observer_poles): objective 1.51985 with them, 0.701542 with the configured weights reused
shlnn:
  ros__parameters:
    observer_poles: [4.729807031359836, 4.729807031359836, 9.347271781114273, 5.898946470030984,
      5.898946470030984, 4.654303692295277]
    rate_scale: 0.0004950159553733195
    e_modification: 0.1696174638729098
    max_weight_drift: 0.688015432042706
    weights: shlnn-A.weights.json
