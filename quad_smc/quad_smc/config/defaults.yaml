# quad_smc's defaults: the controller (Table 3 gains, the reference of Section IV), in ROS 2
# parameter-file format (`<section>: ros__parameters: ...`). quad_bringup's run
# configuration (bringup/quad_bringup/config/default.yaml) is assembled from this file and
# the other cores' (quad_plant, quad_observers); `quad fly --set controller.KEY=VALUE` and
# the named configurations change these values there. Values are the paper's (Akhtar et al.
# 2024, Table 3) unless a comment says otherwise; see docs/configuration.md and
# docs/paper-decisions.md.

controller:
  ros__parameters:
    feedback: mlnn              # observer whose estimate feeds the controller (`quad switch` changes it)
    # When the feedback observer publishes a non-finite estimate, or is this long (wall s)
    # behind another observer (lockstep; realtime: it misses its QoS deadline or loses
    # liveliness, run.realtime), the controller falls back to the first healthy one of these.
    # The order is measured (docs/protocol.md "Fallback"): tracking with each observer
    # feeding, 26 s in-process flights, seeds 1-3, case A: EKF 0.28 m, SMO 0.70, MLNN 1.85,
    # SHLNN 2.00; MLNN feedback diverges in cases B and C. (Was mlnn, shlnn, ekf, smo.)
    fallback_order: [ekf, smo, shlnn, mlnn]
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
