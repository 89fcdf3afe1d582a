# Source this (". ros_ws/env.sh") for a shell that can run the suite: the venv, the colcon
# install (AMENT_PREFIX_PATH, PYTHONPATH) and localhost-only discovery.
_ws="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
# shellcheck disable=SC1091
. "$(dirname "$_ws")/.venv/bin/activate"
# shellcheck disable=SC1091
. "$_ws/install/setup.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# Large shared-memory segment for the 360 KB images (see config/fastdds.xml).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$(dirname "$_ws")/config/fastdds.xml}"
unset _ws
