# quad_plant's defaults: the vehicle (Tables 1-2; shared by every node) and the plant, in
# ROS 2 parameter-file format (`<section>: ros__parameters: ...`). quad_bringup's run
# configuration (bringup/quad_bringup/config/default.yaml) is assembled from this file and
# the other cores' (quad_smc, quad_observers); `quad fly --set SECTION.KEY=VALUE` and the
# named configurations change these values there. Values are the paper's (Akhtar et al.
# 2024, Tables 1-2) unless a comment says otherwise; see docs/configuration.md and
# docs/paper-decisions.md.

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
    # Table 3 gains (see docs/paper-decisions.md); default T = 0.025 s (a plausible decimal slip), config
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
      # `strong-wind`) gives 1.45 m/s^2 rms gust accelerations, see docs/paper-decisions.md.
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
