#!/usr/bin/env bash
# The main job: set up and build everything, then train SA (M = 15, N = 4, individual termination)
# against a server on loopback, evaluate it on 100 test scenarios of each size beside the MVP
# resolver and the no-action baseline, and write report/report.md with the table and pictures.
#   ATCSIM_TRAIN_MINUTES  training budget in minutes (default 13)
#   ATCSIM_SCENARIOS      test scenarios per aircraft count (default 100)
#   ATCSIM_TRAIN_ARGS     training arguments (default: the tuned short-budget settings below)
source "$(dirname "$0")/common.sh"
"$ROOT/scripts/setup.sh" --main-only
log "training and evaluating (report in $ROOT/report)"
"$VENV/bin/python" -m atcsim.report --minutes "${ATCSIM_TRAIN_MINUTES:-13}" \
  --scenarios "${ATCSIM_SCENARIOS:-100}" --out "$ROOT/report" \
  --train-args "${ATCSIM_TRAIN_ARGS:-$SHORT_BUDGET_TRAIN_ARGS}"
