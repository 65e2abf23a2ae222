"""Sliding mode controller (eq. 30-36) with x-y outer loop and the reference trajectory; and its ROS 2 node."""
