"""The quadsitl message contract: topic names, QoS, frames and conversions between the paper state vector and ROS 2 messages."""
