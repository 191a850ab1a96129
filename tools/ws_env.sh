# Source this file (bash or zsh) for a shell where `terrain-jump`, the
# generated message packages (`python -c 'import terrain_msgs.msg'`) and the
# nodes (`ros2_ws/install/<pkg>/lib/<pkg>/<exe>`) work:
#
#   source tools/ws_env.sh
#
# It activates .venv, puts the venv's ROS 2 prefix on AMENT_PREFIX_PATH and
# CMAKE_PREFIX_PATH, sources ros2_ws/install/setup.bash and keeps DDS on this
# machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless already set).
# Run `make setup` first (make test / make demo do it too).

if [ -n "${BASH_SOURCE:-}" ]; then
  _tj_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
elif [ -n "${ZSH_VERSION:-}" ]; then
  # shellcheck disable=SC2296
  _tj_root=$(cd "$(dirname "${(%):-%x}")/.." && pwd)
else
  _tj_root=$(pwd)
fi

if [ ! -f "$_tj_root/.venv/bin/activate" ] || [ ! -f "$_tj_root/ros2_ws/install/setup.bash" ]; then
  echo "tools/ws_env.sh: the workspace is not set up: run \`make setup\` in $_tj_root" >&2
  unset _tj_root
  return 1 2>/dev/null || exit 1
fi

# shellcheck disable=SC1091
. "$_tj_root/.venv/bin/activate"
_tj_prepend() {  # _tj_prepend VAR DIR: put DIR first in the path list VAR, once
  local _cur
  eval "_cur=\${$1:-}"
  case ":$_cur:" in
    *":$2:"*) ;;
    *) if [ -n "$_cur" ]; then export "$1=$2:$_cur"; else export "$1=$2"; fi ;;
  esac
}
_tj_prepend AMENT_PREFIX_PATH "$VIRTUAL_ENV"
_tj_prepend CMAKE_PREFIX_PATH "$VIRTUAL_ENV"
# The venv's ROS libraries, as the wheels' start-up hook would add them (so that
# programs other than python see them too).
for _tj_lib in "$VIRTUAL_ENV"/lib/python3.11/site-packages/ros_*.libs "$VIRTUAL_ENV/lib"; do
  [ -d "$_tj_lib" ] && _tj_prepend LD_LIBRARY_PATH "$_tj_lib"
done
# colcon's setup scripts use unset variables: no `set -u` while they run.
case $- in *u*) _tj_nounset=1; set +u ;; *) _tj_nounset= ;; esac
if [ -n "${ZSH_VERSION:-}" ]; then
  # shellcheck disable=SC1091
  . "$_tj_root/ros2_ws/install/setup.zsh"
else
  # shellcheck disable=SC1091
  . "$_tj_root/ros2_ws/install/setup.bash"
fi
[ -n "$_tj_nounset" ] && set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
unset _tj_root _tj_lib _tj_nounset
unset -f _tj_prepend
