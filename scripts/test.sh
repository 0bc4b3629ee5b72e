#!/usr/bin/env bash
# Runs every test: installs what is missing, builds, runs the Catch2 suite and the pytest suite
# (real atcsim-server processes on loopback), checks that the Release build (AVX2 where the
# machine has it) and a Debug build for the x86-64 baseline both produce the committed reference
# digest, runs the tests again against sanitized builds (scripts/sanitize.sh), and fuzzes each
# parser of outside input briefly (scripts/fuzz.sh).
source "$(dirname "$0")/common.sh"
"$ROOT/scripts/setup.sh"

log "C++ tests (ctest)"
ctest --test-dir "$BUILD_DIR" --output-on-failure --no-tests=error -j "$(nproc)"

log "Python client and integration tests (pytest, real server on loopback)"
ATCSIM_BUILD_DIR="$BUILD_DIR" "$VENV/bin/python" -m pytest -q -rs "$ROOT/tests/python"

log "determinism across build types, instruction sets and commits (digests vs the reference)"
# ctest has checked the Release build against tests/reference_digest.txt; the baseline Debug build
# must print the same lines.
cmake -S "$ROOT" -B "$BUILD_DIR-debug" -G Ninja -DCMAKE_BUILD_TYPE=Debug \
  -DATCSIM_X86_LEVEL=none >/dev/null
cmake --build "$BUILD_DIR-debug" --target atcsim-digest -j "$(nproc)" >/dev/null
"$BUILD_DIR-debug/atcsim-digest" --check "$ROOT/tests/reference_digest.txt"

log "formatting (clang-format --dry-run)"
mapfile -t sources < <(cd "$ROOT" && git ls-files '*.cc' '*.h' 2>/dev/null || true)
if [ "${#sources[@]}" -gt 0 ]; then
  (cd "$ROOT" && clang-format --dry-run -Werror "${sources[@]}")
fi
log "sanitizers (ASan + UBSan: every test; TSan: the threaded pools)"
"$ROOT/scripts/sanitize.sh"

log "fuzzing (each parser of outside input for 30 s, from the seed corpus)"
# A fixed seed: a finding reproduces with the same command rather than coming and going.
"$ROOT/scripts/fuzz.sh" 30 1

echo "all checks passed"
