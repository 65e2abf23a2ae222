# quad_observers' defaults: one section per built-in observer (smo, mlnn, shlnn, ekf), in
# ROS 2 parameter-file format (`<section>: ros__parameters: ...`). quad_bringup's run
# configuration (bringup/quad_bringup/config/default.yaml) is assembled from this file and
# the other cores' (quad_plant, quad_smc); `quad fly --set OBSERVER.KEY=VALUE` and the named
# configurations change these values there. Values are the paper's (Akhtar et al. 2024,
# Table 3) unless a comment says otherwise; see docs/configuration.md and
# docs/paper-decisions.md.

smo:
  ros__parameters:
    # Sliding mode observer on each (position, rate) pair with the nominal model (ref. [14]).
    # Channels x, y, z, phi, theta, psi. Linear part: double poles at 5 rad/s (position) and
    # 1 rad/s (attitude: no unmodelled torque, so the model carries the estimate).
    l1: [10.0, 10.0, 10.0, 2.0, 2.0, 2.0]
    l2: [25.0, 25.0, 25.0, 1.0, 1.0, 1.0]
    k1: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
    k2: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
    boundary_layer: [0.2, 0.2, 0.2, 0.2, 0.2, 0.2]   # eps of sat(e/eps)

mlnn:
  ros__parameters:
    # The proposed multi-layer NN Luenberger observer, eq. (10)-(18); see
    # quad_observers/nn_observer.py and docs/configuration.md "MLNN". Section IV.A: 4 sigmoid
    # hidden layers, inputs U1..U4 and the six output errors. Table 3: delta = 248 ->
    # beta_i = gamma_i, eta = 300 -> eta_L, K = 0.008 -> K_M.
    hidden_sizes: [10, 15, 20, 15]
    input_set: paper            # paper: [U1..U4, e_y] (Section IV.A) | state: [x_hat, U] (eq. 6)
                                # | controls: [U1..U4]
    # none: g_hat is the network alone (eq. 10 literally); nominal: g_hat = f_nom(x_hat, u) +
    # network (the network learns what the nominal model misses). The literal form does not
    # fly the vehicle as feedback with the paper's inputs (docs/configuration.md "model_prior"), so nominal is the default.
    model_prior: nominal
    weights: shipped            # shipped (made by `quad train`) | none (small random) | zero | FILE
    weights_sha256: ''          # filled in when the run is configured; recorded in the bag
    # A weights entry records the settings it was trained at (observer_poles, hidden_sizes,
    # input_set, model_prior, nominal vehicle); at construction the observer refuses an entry
    # trained at other ones (refuse), or loads it and records the differences (accept).
    weights_mismatch: refuse    # refuse | accept
    # F_M is not given in the paper: a double pole per channel (rad/s), chosen by measurement.
    observer_poles: [5.0, 5.0, 5.0, 3.0, 3.0, 3.0]
    adapt: true                 # online modified back-propagation, eq. (16)-(18)
    learning_rate_hidden: 248.0 # beta_i = gamma_i (Table 3 delta)
    learning_rate_output: 300.0 # eta_L = gamma_L (Table 3 eta)
    e_modification: 0.008       # K_M (Table 3 K); violates the paper's own condition K_M > 1
    xi: 1.0                     # xi_M > 0 in prod(|W_j|_F + xi_M)
    # Time scaling of every learning rate (not given in the paper). 1 = Table 3 per second at
    # 200 Hz: the estimates leave the envelope the safeguards allow (docs/results.md, the MLNN ablations); 1e-3 measured.
    rate_scale: 0.001
    bias_factor_output_norm: true   # the |b_L| factor of the hidden-bias law (16)
    max_weight_drift: 1.0       # safeguard: |[W_i b_i] - loaded|_F <= drift * max(|loaded|_F, 1)
    max_output: [20.0, 20.0, 20.0, 100.0, 100.0, 100.0]   # clamp of the network output

shlnn:
  ros__parameters:
    # The single-hidden-layer NN observer of ref. [36] (Abdollahi, Talebi & Patel 2006): the
    # same observer and update laws with one hidden layer. 60 neurons: 1,026 parameters, as
    # many as the MLNN's 1,006 (the paper does not size it).
    hidden_sizes: [60]
    input_set: paper
    model_prior: nominal
    weights: shipped
    weights_sha256: ''
    weights_mismatch: refuse
    observer_poles: [5.0, 5.0, 5.0, 3.0, 3.0, 3.0]
    adapt: true
    learning_rate_hidden: 248.0
    learning_rate_output: 300.0
    e_modification: 0.008
    xi: 1.0
    rate_scale: 0.001
    bias_factor_output_norm: true
    max_weight_drift: 1.0
    max_output: [20.0, 20.0, 20.0, 100.0, 100.0, 100.0]

ekf:
  ros__parameters:
    # Extended Kalman filter on the nominal model with the sensor's held noise as six extra
    # states (quad_observers/ekf.py; beyond the paper). Channels x, y, z, phi, theta, psi.
    # Picked by offline replay of 100 s flights (seed 1), case A first, B and C as a check:
    # q on the accelerations is large on x, y (coloured gusts, which a small q pushes into
    # phi, theta through the thrust direction) and on z (thrust lag; the mass of cases B, C),
    # and puts the phi, theta NIS near 1 per channel. The position rows' q and the extra
    # variance hardly matter below these values (1e-8 extra variance costs 30 % on rates).
    noise_model: held           # held: renew the noise states at each hold | white: R = variance per step
    process_noise_accel: [3.0, 3.0, 1.0, 0.1, 0.1, 0.01]   # q on the rate rows, (m/s^2)^2 s, (rad/s^2)^2 s
    process_noise_pos: [1.0e-8, 1.0e-8, 1.0e-8, 1.0e-8, 1.0e-8, 1.0e-8]   # q on position/angle rows, m^2/s, rad^2/s
    initial_std_pos: [1.0, 1.0, 1.0, 0.5, 0.5, 0.5]        # P0 on x, y, z (m), phi, theta, psi (rad)
    initial_std_rate: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]       # P0 on the rates (m/s, rad/s); rates start at 0
    extra_measurement_variance: 1.0e-10                    # added to R for conditioning (m^2, rad^2)
