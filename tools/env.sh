# Source this file to get the workspace environment in your shell:
#   source tools/env.sh
# It activates the project's virtual environment (made by tools/setup.sh), makes its
# prefix the ROS 2 underlay, and sources the colcon install space when it exists.
# With a system ROS 2 Jazzy, source /opt/ros/jazzy/setup.bash and install/setup.bash instead.
_mosts_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
_mosts_venv="${MOSTS_VENV:-$_mosts_root/.venv}"
if [ ! -x "$_mosts_venv/bin/python" ]; then
  echo "tools/env.sh: no environment at $_mosts_venv; run 'make setup' first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_mosts_venv/bin/activate"
export AMENT_PREFIX_PATH="$_mosts_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_mosts_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Fast DDS over UDP on the loopback interface, no shared memory (config/fastdds_localhost_udp.xml
# says why: a killed node can stall the others' publish() for seconds). The profile only
# applies with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT (with LOCALHOST rmw_fastrtps
# puts its own transports in). An own FASTRTPS_DEFAULT_PROFILES_FILE is left alone.
if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="$_mosts_root/config/fastdds_localhost_udp.xml"
  export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
fi
export MOSTS_ROOT="$_mosts_root"
mkdir -p "$_mosts_root/log"
if [ -f "$_mosts_root/install/setup.sh" ]; then
  COLCON_CURRENT_PREFIX="$_mosts_root/install" . "$_mosts_root/install/setup.sh"
fi
unset _mosts_root _mosts_venv
