# Source this file (`source env.sh`) for an interactive shell with the project's environment:
# the virtual environment, the colcon install space (what `ros2 run` would see) and every package's
# executables on PATH. `make build` must have run once.
_pend_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
source "$_pend_root/.venv/bin/activate"
source "$_pend_root/install/setup.sh"
for _pkg in "$_pend_root"/install/*/lib/*/; do
  case ":$PATH:" in *":${_pkg%/}:"*) ;; *) PATH="${_pkg%/}:$PATH" ;; esac
done
export PATH
# Keep this project's DDS traffic on this machine.
# Small least-squares problems: one BLAS thread each (two threads on two busy cores are ~40x slower).
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
unset _pkg _pend_root
