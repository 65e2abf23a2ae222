# Source this file to enter the quadsitl environment (ros2_ws/run does it for you).
# Sets what the ROS 2 PyPI wheels leave unset, and keeps DDS on this machine.
_QUAD_WS="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
export VIRTUAL_ENV="$_QUAD_WS/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
# The wheels put the ament index and message definitions under sys.prefix/share.
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# DDS stays on loopback unless the user opts in (QUAD_DISCOVERY_RANGE=SUBNET).
# The per-run ROS_DOMAIN_ID is chosen by the project's code (launcher, test fixtures).
export ROS_AUTOMATIC_DISCOVERY_RANGE="${QUAD_DISCOVERY_RANGE:-LOCALHOST}"
# Fast DDS defaults (ros2_ws/fastdds.xml): reliable writers heartbeat every 50 ms, so a sample
# a busy reader lost is repaired in well under run.timeout_s (Fast DDS's own period is 3 s).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_QUAD_WS/fastdds.xml}"
export PYTHONDONTWRITEBYTECODE=1
unset _QUAD_WS
