# Source this file (". ./env.sh") to get a shell where `ros2 run <pkg> <exe>`, `exo-eval` and
# `exo-sim` work. Needs `make setup` once. Safe to source twice.
_exo_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [ ! -x "$_exo_root/.venv/bin/python" ]; then
  echo "env.sh: $_exo_root/.venv is missing: run 'make setup' first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
. "$_exo_root/.venv/bin/activate"
# The PyPI ROS 2 wheels install their ament index into the venv prefix; the venv does not say so.
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
if [ -f "$_exo_root/ros_ws/install/local_setup.bash" ] && [ -n "${BASH_VERSION:-}" ]; then
  # shellcheck disable=SC1091
  . "$_exo_root/ros_ws/install/local_setup.bash"
elif [ -f "$_exo_root/ros_ws/install/local_setup.sh" ]; then
  # shellcheck disable=SC1091
  COLCON_CURRENT_PREFIX="$_exo_root/ros_ws/install" . "$_exo_root/ros_ws/install/local_setup.sh"
fi
case ":$PATH:" in
  *":$_exo_root/bin:"*) ;;
  *) export PATH="$_exo_root/bin:$PATH" ;;
esac
# Project front end for `ros2 run`, only where no real ros2cli exists (never shadow it).
if ! command -v ros2 >/dev/null 2>&1; then
  export PATH="$_exo_root/bin/ros2-frontend:$PATH"
fi
# Safe default: discovery stays on this machine unless the user opts out.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# LOCALHOST only limits where Fast DDS looks for peers; its sockets still listen on every
# interface. This profile binds the transports to loopback and shared memory as well
# (docs/security.md). A profile of the user's own is never replaced; with another range an
# earlier source's profile is taken back.
_exo_profile="$_exo_root/config/fastdds_localhost.xml"
if [ "$ROS_AUTOMATIC_DISCOVERY_RANGE" = "LOCALHOST" ]; then
  if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ] && [ -z "${FASTDDS_DEFAULT_PROFILES_FILE:-}" ] \
      && [ -f "$_exo_profile" ]; then
    # Fast DDS 2.x reads the first name, 3.x the second
    export FASTRTPS_DEFAULT_PROFILES_FILE="$_exo_profile"
    export FASTDDS_DEFAULT_PROFILES_FILE="$_exo_profile"
  fi
else
  if [ "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" = "$_exo_profile" ]; then
    unset FASTRTPS_DEFAULT_PROFILES_FILE
  fi
  if [ "${FASTDDS_DEFAULT_PROFILES_FILE:-}" = "$_exo_profile" ]; then
    unset FASTDDS_DEFAULT_PROFILES_FILE
  fi
fi
unset _exo_profile
export EXO_REPO_ROOT="$_exo_root"
unset _exo_root
