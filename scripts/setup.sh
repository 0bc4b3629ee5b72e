#!/usr/bin/env bash
# Installs everything atcsim needs on a fresh Debian 12 machine, builds the C++ server and tools,
# and installs the Python client into a project-local virtual environment (.venv).
source "$(dirname "$0")/common.sh"
# --no-python: only the C++ server and tools (the server Docker image).
install_debian_packages
build_cpp Release
if [ "${1:-}" != "--no-python" ]; then
  setup_python
fi
