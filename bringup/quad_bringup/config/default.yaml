# quadsitl default configuration, in ROS 2 parameter-file format: one section per node
# (`<node>: ros__parameters: ...`), plus `run` (the launcher) and `vehicle` (shared by every
# node). `quad fly --set SECTION.KEY.SUBKEY=VALUE` addresses any value below; named
# configurations in this folder are overlays on this file and may only change keys that
# exist here. Values are the paper's (Akhtar et al. 2024, Tables 1-3) unless a comment says
# otherwise; see README "Configuration" and shared notes "paper-decisions".
run:
  ros__parameters:
    case: A                     # parameter case of the *plant* (Table 2): A, B or C
    seed: 1                     # one seed; every random source draws its own stream from it
    duration_s: 100.0           # flight length (reference: climb to 15 m by 50 s, return by 100 s)
    rate_hz: 200.0              # step rate of the graph (dt = 1/rate)
    mode: lockstep              # lockstep | realtime
    timeout_s: 2.0              # wall time the plant waits for a node before dropping it (lockstep)
    startup_timeout_s: 30.0     # wall time allowed for discovery and matching before step 0
    recorder_window_steps: 100  # the plant runs at most this many steps ahead of the recorder
    observers: [mlnn, shlnn, ekf, smo]   # observer nodes to start (+ the truth oracle if `truth_oracle`)
    observer_classes: {}        # name -> MODULE:CLASS for observers that are not built in
    truth_oracle: false         # also start the diagnostic `truth` observer
    replay_source: ''           # set by `quad replay`: the bag the plant node plays instead of flying

vehicle:
  ros__parameters:
    # Table 2, one column per case. l and Jr from Table 1 (the paper states them; Bouabdallah's
    # OS4 has l = 0.23). d: Table 2 (7.5e-7 in case A; Table 1 prints 7.15e-7).
    cases:
      A: {mass: 0.65, Ix: 7.5e-3, Iy: 7.5e-3, Iz: 1.3e-2, b: 3.13e-5, d: 7.5e-7}
      B: {mass: 1.7, Ix: 9.0e-3, Iy: 9.0e-3, Iz: 2.0e-2, b: 3.5e-5, d: 8.0e-7}
      C: {mass: 2.3, Ix: 11.0e-3, Iy: 11.0e-3, Iz: 3.0e-2, b: 4.0e-5, d: 8.5e-7}
    nominal_case: A             # the model observers (and by default the controller) assume
    arm_length: 0.26            # l (m), Table 1
    rotor_inertia: 6.0e-5       # Jr (kg m^2), Table 1 (I_r)
    gravity: 9.81
    rotor_speed_min: 0.0        # rad/s
    rotor_speed_max: 600.0      # rad/s; >= 1.3 x case-C hover (376 rad/s), not given in the paper

plant:
  ros__parameters:
    substeps: 2                 # RK4 substeps per graph step (2.5 ms at 200 Hz)
    # Actuator e^{-Ts}/(beta s + 1) per rotor speed. The paper's T = 0.25 s does not fly with
    # Table 3 gains (see README); default T = 0.025 s (a plausible decimal slip), config
    # `paper-literal` keeps 0.25 s. beta is not given in the paper.
    actuator:
      time_constant_s: 0.02     # beta
      delay_s: 0.025            # T; rounded to whole steps (0.025 s = 5 steps at 200 Hz)
    wind:
      enabled: true
      w20_kt: 15.0              # light turbulence (Simulink Dryden block default)
      azimuth_deg: 0.0          # direction the wind comes from, clockwise from north
      altitude_m: 10.0          # fixed turbulence altitude: a stationary process
      airspeed_mps: 0.0         # advection speed V; 0 = use W20 (the mean wind speed)
      # k_w (1/s): disturbance acceleration k_w * v_wind on xdot, ydot, zdot. 0.3 1/s is a
      # linear drag of 0.2 kg/s on the 0.65 kg vehicle; the notes' k_w = 1 (config
      # `strong-wind`) gives 1.45 m/s^2 rms gust accelerations, see README.
      gain: 0.3
      injection: acceleration   # acceleration | drag  (drag: k_w * (v_wind - v))
    noise:
      enabled: true
      variance: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01]   # x, y, z, phi, theta, psi (m^2, rad^2)
      hold_s: 0.1               # Simulink Random Number block sample time; a whole number of steps
    initial:
      xy_halfwidth_m: 0.5       # x0, y0 ~ U(-h, h), seeded
      z_m: 0.0                  # on the ground
    envelope:
      max_tilt_rad: 1.2
      max_distance_m: 100.0
      max_speed_mps: 30.0

controller:
  ros__parameters:
    feedback: mlnn              # observer whose estimate feeds the controller (`quad switch` changes it)
    # When the feedback observer publishes a non-finite estimate, or is this long (wall s)
    # behind another observer, the controller falls back to the first of these that runs.
    fallback_order: [mlnn, shlnn, ekf, smo]
    fallback_timeout_s: 1.0
    model: nominal              # nominal | case : vehicle parameters the control law uses
    # Table 3: channels x, y, z, phi, theta, psi (k = 1, 3, 5, 7, 9, 11)
    kp: [0.01, 0.002, 5.25, 0.025, 0.025, 0.0002]
    kd: [1.0, 1.0, 3.75, 3.5, 3.5, 2.5]
    ks: [4.0, 3.75, 5.5, 6.0, 6.0, 5.0]
    # p_k of eq. (34), not given in the paper: 2 on x, y softens the outer loop (whose fast
    # pole otherwise sits at the attitude loop's bandwidth), 1 elsewhere.
    boundary_layer: [2.0, 2.0, 1.0, 1.0, 1.0, 1.0]
    max_tilt_rad: 0.3           # clip of the combined desired tilt from the x-y loop
    attitude_ref_filter_hz: 2.0 # filtered differentiators for phi_d, theta_d rates
    yaw_torque_over_l: false    # eq. (36) divides U4 by l too; false = plant's psi'' = U4/Iz
    reference:
      x_m: 1.0                  # unit step on x and y from t = 0
      y_m: 1.0
      climb_to_m: 15.0          # z ramps 0 -> 15 m over [0, climb_s]
      climb_s: 50.0
      descend_to_m: 5.0         # then z ramps down to 5 m while x, y return to 0
      descend_s: 40.0           # over [climb_s, climb_s + descend_s]
      return_xy_at_s: 50.0      # x, y steps back to 0 at this time
      yaw_rad: 0.0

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
    # quad_observers/nn_observer.py and README "Neural observers". Section IV.A: 4 sigmoid
    # hidden layers, inputs U1..U4 and the six output errors. Table 3: delta = 248 ->
    # beta_i = gamma_i, eta = 300 -> eta_L, K = 0.008 -> K_M.
    hidden_sizes: [10, 15, 20, 15]
    input_set: paper            # paper: [U1..U4, e_y] (Section IV.A) | state: [x_hat, U] (eq. 6)
                                # | controls: [U1..U4]
    # none: g_hat is the network alone (eq. 10 literally); nominal: g_hat = f_nom(x_hat, u) +
    # network (the network learns what the nominal model misses). The literal form does not
    # fly the vehicle as feedback with the paper's inputs (README), so nominal is the default.
    model_prior: nominal
    weights: shipped            # shipped (made by `quad train`) | none (small random) | FILE
    weights_sha256: ''          # filled in when the run is configured; recorded in the bag
    # F_M is not given in the paper: a double pole per channel (rad/s), chosen by measurement.
    observer_poles: [5.0, 5.0, 5.0, 3.0, 3.0, 3.0]
    adapt: true                 # online modified back-propagation, eq. (16)-(18)
    learning_rate_hidden: 248.0 # beta_i = gamma_i (Table 3 delta)
    learning_rate_output: 300.0 # eta_L = gamma_L (Table 3 eta)
    e_modification: 0.008       # K_M (Table 3 K); violates the paper's own condition K_M > 1
    xi: 1.0                     # xi_M > 0 in prod(|W_j|_F + xi_M)
    # Time scaling of every learning rate (not given in the paper). 1 = Table 3 per second at
    # 200 Hz: the estimates leave the envelope the safeguards allow (README); 1e-3 measured.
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

training:
  ros__parameters:
    # `quad train`: offline training data and back-propagation (see bringup train.py).
    # Case-A in-process flights; seeds >= 1000000 are reserved for training and refused as
    # run seeds, so every evaluation is out of sample.
    case: A
    seeds: [1000001, 1000002, 1000003, 1000004, 1000005, 1000006, 1000007, 1000008]
    validation_seeds: [1000009]
    duration_s: 100.0
    feedback: smo               # observer flying the data flights (realistic, noisy U)
    # Excitation: each flight draws its own reference (uniform in these ranges) and wind gain.
    excitation:
      xy_step_m: [-2.0, 2.0]
      climb_to_m: [5.0, 20.0]
      climb_s: [30.0, 60.0]
      return_xy_at_s: [20.0, 60.0]
      wind_gain: [0.0, 1.0]
    # KIND/INPUT_SET/MODEL_PRIOR entries to train (the configured ones must be among them)
    variants: [mlnn/paper/nominal, shlnn/paper/nominal, mlnn/paper/none, shlnn/paper/none,
               mlnn/state/none, mlnn/controls/nominal]
    target_filter_hz: 0.0       # low-pass of the acceleration target (0: the raw one-step target)
    epochs: 30                  # round 0: teacher-forced error inputs
    closed_loop_rounds: 0       # then rounds adding the inputs the observer itself produces
    round_epochs: 10
    batch_size: 256
    learning_rate: 0.003
    init_seed: 7
    small:                      # `quad train --small`: a quick recipe for tests
      seeds: [1000001, 1000002]
      validation_seeds: [1000009]
      duration_s: 20.0
      epochs: 3
      variants: [mlnn/paper/nominal, shlnn/paper/nominal]
