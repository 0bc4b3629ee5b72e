#!/usr/bin/env bash
# Runs every test: installs what is missing, builds, runs the Catch2 suite and the pytest suite
# (real atcsim-server processes on loopback), and checks that a Debug build for the x86-64
# baseline and the Release build (AVX2 where the machine has it) produce the same bits, and runs
# the tests again against sanitized builds (scripts/sanitize.sh).
source "$(dirname "$0")/common.sh"
"$ROOT/scripts/setup.sh"

log "C++ tests (ctest)"
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$(nproc)"

log "Python client and integration tests (pytest, real server on loopback)"
ATCSIM_BUILD_DIR="$BUILD_DIR" "$VENV/bin/python" -m pytest -q "$ROOT/tests/python"

log "determinism across build types and instruction sets (Release vs baseline Debug digests)"
cmake -S "$ROOT" -B "$BUILD_DIR-debug" -G Ninja -DCMAKE_BUILD_TYPE=Debug \
  -DATCSIM_X86_LEVEL=none >/dev/null
cmake --build "$BUILD_DIR-debug" --target atcsim-digest -j "$(nproc)" >/dev/null
release="$("$BUILD_DIR/atcsim-digest")"
debug="$("$BUILD_DIR-debug/atcsim-digest")"
echo "$release"
if [ "$release" != "$debug" ]; then
  echo "Release and Debug digests differ:" >&2
  diff <(echo "$release") <(echo "$debug") >&2 || true
  exit 1
fi
echo "Release and Debug digests match"

log "formatting (clang-format --dry-run)"
mapfile -t sources < <(cd "$ROOT" && git ls-files '*.cc' '*.h' 2>/dev/null || true)
if [ "${#sources[@]}" -gt 0 ]; then
  (cd "$ROOT" && clang-format --dry-run -Werror "${sources[@]}")
fi
log "sanitizers (ASan + UBSan: every test; TSan: the threaded pools)"
"$ROOT/scripts/sanitize.sh"

echo "all checks passed"
