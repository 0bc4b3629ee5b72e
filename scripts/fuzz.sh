#!/usr/bin/env bash
# Fuzzes every parser of outside input with libFuzzer: the request decoder (and the service
# behind it), the env config and its params, the scenario JSON loader, the server's flags and
# the snapshot reader.
#   scripts/fuzz.sh [SECONDS [SEED]]  each target for SECONDS (default 60) from the seed corpus;
#                                     SEED fixes libFuzzer's choices (default: a new one each run)
# Builds the targets with clang, ASan and UBSan in $BUILD_DIR-fuzz (Debian's clang-14 and its
# libFuzzer, installed when missing). New inputs go to a scratch corpus, not to the checked-in
# one; a crash leaves its input in $BUILD_DIR-fuzz/crashes and fails the run: copy it into
# tests/fuzz/regressions/TARGET/ and fix the bug, and the tests replay it from then on.
# Prints each target's executions per second and how many inputs it ran.
source "$(dirname "$0")/common.sh"

seconds="${1:-60}"
seed="${2:-0}"  # libFuzzer's 0: a random seed, printed in each target's log
DEB_PACKAGES=(clang-14 libclang-rt-14-dev llvm-14 cmake ninja-build)
install_debian_packages

fuzz_dir="$BUILD_DIR-fuzz"
targets=(request env_config scenario_json server_flags state)
BUILD_CPP_OPTIONS=(-DATCSIM_FUZZ=ON -DATCSIM_BUILD_TESTS=OFF -DATCSIM_BUILD_BENCH=OFF
  -DATCSIM_SANITIZE=address,undefined,fuzzer-no-link)
CC=clang-14 CXX=clang++-14 build_cpp RelWithDebInfo "$fuzz_dir" "${targets[@]/#/fuzz_}"

export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:symbolize=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export ASAN_SYMBOLIZER_PATH="$(command -v llvm-symbolizer-14 || true)"
mkdir -p "$fuzz_dir/crashes"
summary=()
failed=0
for target in "${targets[@]}"; do
  scratch="$fuzz_dir/corpus/$target"
  mkdir -p "$scratch"
  dict=()
  [ -f "$ROOT/tests/fuzz/$target.dict" ] && dict=(-dict="$ROOT/tests/fuzz/$target.dict")
  log "fuzzing $target for $seconds s"
  out="$fuzz_dir/$target.log"
  # -rss_limit_mb: a target's caps keep it far below this; -timeout: one input longer than this
  # is a hang to report.
  if "$fuzz_dir/fuzz_$target" "$scratch" "$ROOT/tests/fuzz/corpus/$target" "${dict[@]}" \
      -max_total_time="$seconds" -seed="$seed" -timeout=10 -rss_limit_mb=2048 -max_len=4096 \
      -print_final_stats=1 -artifact_prefix="$fuzz_dir/crashes/$target-" >"$out" 2>&1; then
    status="ok"
  else
    status="FAILED (input in $fuzz_dir/crashes, log in $out)"
    failed=1
    tail -40 "$out" >&2
  fi
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$out")
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$out")
  corpus=$(find "$scratch" -type f | wc -l)
  summary+=("$(printf '%-14s %10s runs %8s exec/s %6s inputs in its corpus  %s' "$target" \
    "${runs:-?}" "${rate:-?}" "$corpus" "$status")")
done
log "fuzzing: ${seconds} s per target"
printf '%s\n' "${summary[@]}"
exit "$failed"
