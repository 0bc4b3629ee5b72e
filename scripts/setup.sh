#!/usr/bin/env bash
# Installs everything atcsim needs on a fresh Debian 12 machine, builds the C++ server and tools,
# and installs the Python client into a project-local virtual environment (.venv).
source "$(dirname "$0")/common.sh"
#   --no-python   only the C++ side (the server Docker image)
#   --main-only   build only what the main job runs (server, tools, Python protocol module)
python=1 targets=()
for arg in "$@"; do
  case "$arg" in
    --no-python) python=0 ;;
    --main-only) targets=(atcsim-server atcsim-baseline atcsim_proto_py) ;;
    *) echo "setup.sh: unknown option $arg" >&2; exit 2 ;;
  esac
done
install_debian_packages
build_cpp Release "$BUILD_DIR" "${targets[@]}"
if [ "$python" -eq 1 ]; then
  setup_python
fi
