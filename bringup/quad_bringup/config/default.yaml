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
    observers: [smo]            # observer nodes to start (the truth oracle is added by `truth_oracle`)
    observer_classes: {}        # name -> MODULE:CLASS for observers that are not built in
    truth_oracle: false         # also start the diagnostic `truth` observer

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
    feedback: smo               # observer whose estimate feeds the controller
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
