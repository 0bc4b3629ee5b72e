#!/usr/bin/env bash
# Installs everything atcsim needs on a fresh Debian 12 machine, builds the C++ server and tools,
# and installs the Python client into a project-local virtual environment (.venv).
source "$(dirname "$0")/common.sh"
#   --no-python   only the C++ side (the server Docker image)
#   --main-only   only what the main job runs: the Python package with its own server
python=1 cpp=1 extras=""
for arg in "$@"; do
  case "$arg" in
    --no-python) python=0 ;;
    --main-only) cpp=0 extras=learn ;;
    *) echo "setup.sh: unknown option $arg" >&2; exit 2 ;;
  esac
done
install_debian_packages
if [ "$cpp" -eq 1 ]; then
  build_cpp Release "$BUILD_DIR"
fi
if [ "$python" -eq 1 ]; then
  setup_python $extras
fi
