# Source this file (bash) to use the built workspace: `source scripts/env.sh`.
# It activates the venv of scripts/setup.sh and sources colcon's install/setup.bash, which puts
# the packages' Python modules, libraries and executables on the paths.
_pneu_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_pneu_venv="${PNEU_VENV:-$_pneu_root/.venv}"
if [ ! -f "$_pneu_root/install/setup.bash" ]; then
  echo "scripts/env.sh: $_pneu_root/install is missing: run scripts/setup.sh (or make setup) first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_pneu_venv/bin/activate"
if [ "${ROS_DISTRO:-}" != "jazzy" ]; then
  # pip mode: the venv prefix is itself an ament prefix (doc/ros.md, section
  # 'ROS 2 from PyPI wheels')
  export AMENT_PREFIX_PATH="$_pneu_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi
# colcon's setup scripts read unset variables: relax nounset while sourcing them
_pneu_u=$(set +o | grep nounset); set +u
# shellcheck disable=SC1091
source "$_pneu_root/install/setup.bash"
eval "$_pneu_u"
export PNEU_ROOT="$_pneu_root"
# keep discovery on this machine unless the user chose otherwise
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
unset _pneu_root _pneu_venv _pneu_u
