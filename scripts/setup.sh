#!/usr/bin/env bash
# Installs everything atcsim needs on a fresh Debian 12 machine and builds it.
source "$(dirname "$0")/common.sh"
install_debian_packages
build_cpp Release
