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
# The compiled kernels (quad_msgs_py.jit, docs/performance.md): numba keeps their machine code
# here, so a node loads it instead of compiling it (ros2_ws/run compiles them ahead).
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$_QUAD_WS/.numba-cache}"
# The same floating-point numbers on every x86_64 machine with AVX2 (docs/testing.md "Numerics:
# golden data"): OpenBLAS picks its kernels by CPU and numpy dispatches AVX-512 loops where the
# CPU has them, and both round differently (an AVX-512 machine's EKF left the golden data by
# 1.7e-11 in 1000 steps). Pinned to OpenBLAS's Haswell kernels and numpy without AVX-512;
# a user's own setting of either variable wins.
if [ "$(uname -m)" = x86_64 ] && grep -qw avx2 /proc/cpuinfo 2>/dev/null \
    && grep -qw fma /proc/cpuinfo 2>/dev/null; then
  export OPENBLAS_CORETYPE="${OPENBLAS_CORETYPE-Haswell}"
  export NPY_DISABLE_CPU_FEATURES="${NPY_DISABLE_CPU_FEATURES-AVX512F AVX512CD AVX512VL AVX512BW AVX512DQ AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR X86_V4}"
  # numba compiles for the same target (no AVX-512 code paths; the kernels use no fastmath,
  # so no reassociation and no fused multiply-add either way).
  export NUMBA_CPU_NAME="${NUMBA_CPU_NAME-haswell}"
fi
unset _QUAD_WS
