#!/usr/bin/env bash
# The main job: set up, build, then run the no-action baseline on the test scenarios and print
# the metrics table.
source "$(dirname "$0")/common.sh"
"$ROOT/scripts/setup.sh"
log "no-action baseline on the test set (M = 10, 15, 20; ${ATCSIM_SCENARIOS:-1000} scenarios each)"
"$BUILD_DIR/atcsim-baseline" --env SA --set test --aircraft 10,15,20 \
  --scenarios "${ATCSIM_SCENARIOS:-1000}"
