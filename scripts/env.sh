# Source me: `source scripts/env.sh` (bash). Activates tog's venv and the colcon workspace,
# and keeps DDS discovery on this machine. Run `make setup` first.
_tog_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ ! -f "$_tog_root/.venv/bin/activate" ] || [ ! -f "$_tog_root/ros2_ws/install/setup.bash" ]; then
  echo "tog: no venv or workspace build under $_tog_root; run 'make setup' first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_tog_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# colcon's setup scripts read unset variables; relax nounset while sourcing
case $- in *u*) _tog_nounset=1; set +u;; *) _tog_nounset=0;; esac
# shellcheck disable=SC1091
source "$_tog_root/ros2_ws/install/setup.bash"
[ "$_tog_nounset" = 1 ] && set -u
# Security default: DDS discovery stays on localhost. Override only on purpose.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export TOG_ROOT="$_tog_root"
unset _tog_root _tog_nounset
