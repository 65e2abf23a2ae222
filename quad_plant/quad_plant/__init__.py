"""Nonlinear quadrotor plant (Akhtar et al. eq. 1-3): rotor mixing, actuator lag and delay, Dryden gusts, measurement noise; and its ROS 2 node."""
