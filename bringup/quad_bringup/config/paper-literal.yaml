# The paper's literal values where the default deviates (see docs/paper-decisions.md):
# actuator delay T = 0.25 s (Section IV.B), Table 1's drag coefficient d = 7.15e-7 in case A,
# the literal /l on U4, and the neural observers as eq. (10) writes them (g_hat = the
# network alone) with Table 3's learning rates unscaled.
plant:
  ros__parameters:
    actuator:
      delay_s: 0.25
vehicle:
  ros__parameters:
    cases:
      A: {mass: 0.65, Ix: 7.5e-3, Iy: 7.5e-3, Iz: 1.3e-2, b: 3.13e-5, d: 7.15e-7}
controller:
  ros__parameters:
    yaw_torque_over_l: true
mlnn:
  ros__parameters:
    model_prior: none
    rate_scale: 1.0
shlnn:
  ros__parameters:
    model_prior: none
    rate_scale: 1.0
