#!/usr/bin/env bash
# Create (or update) the virtual environment .venv in the checkout and install
# xbridge_ros into it with the PyPI ROS 2 wheels, numba, the test tools and MuJoCo (the
# hopper body, extra `body`).
# Afterwards .venv/bin/ holds muscle_node, protocol_player, body_node and xbridge.
set -euo pipefail
cd "$(dirname "$0")/.."
# The PyPI ROS 2 (Kilted) wheels are built for CPython 3.11 only.
PY="${PYTHON:-$(command -v python3.11 || command -v python3 || true)}"
py_version() { "$1" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null; }
if [ -z "$PY" ] || [ "$(py_version "$PY")" != "3.11" ]; then
  echo "setup.sh: error: needs Python 3.11 (the ROS 2 wheels are cp311), found" \
       "${PY:-no python3} $( [ -n "$PY" ] && py_version "$PY"); set PYTHON=/path/to/python3.11" >&2
  exit 2
fi
if [ -x .venv/bin/python ] && [ "$(py_version .venv/bin/python)" != "3.11" ]; then
  echo "setup.sh: .venv uses Python $(py_version .venv/bin/python); recreating it with 3.11"
  rm -rf .venv
fi
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
pip_quiet() {
  # the machine's pip index prints a warning per missing local mirror folder; hide those
  .venv/bin/python -m pip --quiet --disable-pip-version-check "$@" 2>&1 \
    | { grep -v -e "is ignored: it is neither a file nor a directory" \
          -e "BuildBackendWarning" -e "^ *!!" -e "^ *\*\*\*" -e "^ *$" \
          -e "Please be careful with folders" -e "name as your package" \
          -e "with strategy, WheelFile" || true; }
  return "${PIPESTATUS[0]}"
}
pip_quiet install --upgrade pip "setuptools>=68,<80" wheel
pip_quiet install -e ".[ros,fast,test,body,fit]"
.venv/bin/python -c "import xbridge_ros, rclpy, numba, mujoco, distributed" >/dev/null
# Compile the numba kernels once now (cached next to the sources), so the first node,
# test or demo does not pay for it, and parallel processes do not all compile at once.
echo "compiling the model kernels (once; cached afterwards)..."
.venv/bin/python -c "import xbridge_ros.core.kernels, xbridge_ros.core.mtu_kernels"
echo "set-up done: $(pwd)/.venv (commands in .venv/bin)"
