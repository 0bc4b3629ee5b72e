#!/usr/bin/env bash
# Runs the tests again against sanitized builds (scripts/test.sh calls it after the plain run):
# - AddressSanitizer + UndefinedBehaviorSanitizer: every Catch2 test, then the pytest suite (less
#   the benchmark scripts' tests) with the instrumented atcsim-server behind every socket (the
#   bad-input tests included), and leak checks when each server exits;
# - ThreadSanitizer: the tests of the worker pool and of the env pool, which steps batches on
#   several threads. The service's and the server's tests stay out: Debian's libprotobuf and libzmq
#   are not instrumented. protobuf's map_field.h adds two fields to MapFieldBase under TSan, so
#   instrumented code and the library disagree on the layout (a 20-line program that parses a map
#   into an arena and resets it crashes in the library), and libzmq's lock-free pipes, invisible to
#   TSan, read as races. The service runs requests on one thread apart from that worker pool.
# Any report fails the run: each process writes its reports to a log, and a log is an error.
# Expects scripts/setup.sh to have run (packages and .venv). Build folders: $BUILD_DIR-asan and
# $BUILD_DIR-tsan, kept between runs.
source "$(dirname "$0")/common.sh"

logs="$(mktemp -d)"
trap 'rm -rf "$logs"' EXIT
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:log_path=$logs/asan"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:log_path=$logs/ubsan"
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:log_path=$logs/tsan"

# fail_on_reports STAGE: stops with the reports if any process wrote one.
fail_on_reports() {
  if compgen -G "$logs/*" >/dev/null; then
    echo "$1: sanitizer reports:" >&2
    cat "$logs"/* >&2
    exit 1
  fi
  echo "$1: no sanitizer reports"
}

# sanitized_build SANITIZERS DIR [TARGET...]: build_cpp with -fsanitize=SANITIZERS.
sanitized_build() {
  local BUILD_CPP_OPTIONS=(-DATCSIM_SANITIZE="$1" -DATCSIM_BUILD_BENCH=OFF)
  local dir="$2"
  shift 2
  build_cpp RelWithDebInfo "$dir" "$@"
}

asan_dir="$BUILD_DIR-asan"
sanitized_build address,undefined "$asan_dir"
log "C++ tests under ASan + UBSan"
ctest --test-dir "$asan_dir" --output-on-failure --no-tests=error -j "$(nproc)"
fail_on_reports "C++ tests under ASan + UBSan"
log "Python and integration tests against an ASan + UBSan atcsim-server"
# The benchmark scripts' tests check the scripts' accounting, not the server, and the Ray Tune
# grid's check Tune's trials and resumes: they run once, in scripts/test.sh.
ATCSIM_BUILD_DIR="$asan_dir" ATCSIM_SERVER="$asan_dir/atcsim-server" \
  "$VENV/bin/python" -m pytest -q -rs "$ROOT/tests/python" \
  --ignore "$ROOT/tests/python/test_client_bench.py" --ignore "$ROOT/tests/python/test_core_bench.py" \
  --ignore "$ROOT/tests/python/test_tune_grid.py"
fail_on_reports "pytest against the ASan + UBSan server"

tsan_dir="$BUILD_DIR-tsan"
tsan_tests=(pool_thread_pool_test pool_pool_test)
sanitized_build thread "$tsan_dir" "${tsan_tests[@]}"
log "threaded C++ tests under TSan"
ctest --test-dir "$tsan_dir" --output-on-failure --no-tests=error -j "$(nproc)" \
  -R "^($(IFS='|'; echo "${tsan_tests[*]}")):"
fail_on_reports "threaded C++ tests under TSan"
