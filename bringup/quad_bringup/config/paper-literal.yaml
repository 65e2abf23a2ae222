# The paper's literal values where the default deviates (see README "Paper decisions"):
# actuator delay T = 0.25 s (Section IV.B), Table 1's drag coefficient d = 7.15e-7 in case A.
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
