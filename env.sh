# Source this file (". ./env.sh") to use the hrsg-ftc workspace: the venv, the colcon-built
# hrsg_msgs, the Python packages from src/, the config dir, and DDS kept on loopback.
_hrsg_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
export HRSG_ROOT="$_hrsg_root"
export VIRTUAL_ENV="$_hrsg_root/.venv"
case ":$PATH:" in *":$VIRTUAL_ENV/bin:"*) ;; *) export PATH="$VIRTUAL_ENV/bin:$PATH" ;; esac
_hrsg_msgs="$_hrsg_root/install/hrsg_msgs"
export AMENT_PREFIX_PATH="$_hrsg_msgs:$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export LD_LIBRARY_PATH="$_hrsg_msgs/lib:$VIRTUAL_ENV/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
_hrsg_py="$_hrsg_msgs/lib/python3.11/site-packages"
for _p in "$_hrsg_root"/src/hrsg_*/setup.py; do   # every Python package of src/
  _hrsg_py="$_hrsg_py:${_p%/setup.py}"
done
_hrsg_py="$_hrsg_py:$_hrsg_root/dev"               # studies and benches (hrsg_dev)
export PYTHONPATH="$_hrsg_py${PYTHONPATH:+:$PYTHONPATH}"
export HRSG_CONFIG_DIR="${HRSG_CONFIG_DIR:-$_hrsg_root/config}"
# DDS stays on loopback unless the user configured a plant network.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
unset _hrsg_root _hrsg_msgs _hrsg_py _p
