# Shared by the project's scripts: paths, package installation and the C++ build.
# Sourced, not run.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD_DIR="${ATCSIM_BUILD_DIR:-$ROOT/build}"
VENV="${ATCSIM_VENV:-$ROOT/.venv}"

# Debian packages the build and tests need.
DEB_PACKAGES=(build-essential cmake ninja-build pkg-config libzmq3-dev cppzmq-dev libprotobuf-dev
  protobuf-compiler libeigen3-dev catch2 nlohmann-json3-dev libbenchmark-dev python3 python3-venv
  python3-pip clang-format)

# Training settings for a budget of minutes instead of the paper's 30,000 episodes, chosen by
# measurement (docs/results.md): 16 envs per step with one update per 16 env steps, a lower initial
# temperature; each agent's own reward with stronger priority and drift terms and a price on each
# executed turn; a start from 400 episodes of the MVP resolver (cloned, then kept near by a cloning
# term); a checkpoint every 1000 episodes, since writing the whole replay buffer every 100 took
# time from the updates; and at the end the kept models ranked again on 100 train scenarios that
# training does not play.
SHORT_BUDGET_TRAIN_ARGS="--num-envs 16 --update-every 16 --validate-every 20 --init-alpha 0.1 \
--torch-threads 2 --param reward.individual=1 --param reward.priority=-0.2 \
--param reward.drift=-0.3 --param reward.action_cost=-0.2 --demo-policy mvp --demo-episodes 400 \
--bc-updates 10000 --critic-warmup-updates 3000 --bc-weight 10 --checkpoint-every 1000 \
--selection-scenarios 100"
# The updates' hidden multiplies in bfloat16 where the CPU has bfloat16 instructions; elsewhere
# torch emulates them, which can be slower than float32.
if grep -qwE 'avx512_bf16|amx_bf16' /proc/cpuinfo 2>/dev/null; then
  SHORT_BUDGET_TRAIN_ARGS+=" --bf16-hidden"
fi

log() { printf '\n==> %s\n' "$*"; }

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else
    echo "need root (or sudo) to run: $*" >&2; return 1; fi
}

install_debian_packages() {
  local missing=()
  for p in "${DEB_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ "${#missing[@]}" -gt 0 ]; then
    log "installing Debian packages: ${missing[*]}"
    as_root apt-get update -qq
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      "${missing[@]}"
  fi
}

# pip_install ARGS...: pip install into the venv, tried again when it fails. PyPI's Linux torch
# wheel pulls about 3 GB of CUDA wheels, and one interrupted download once failed a CI run. Wheels
# that completed are in pip's cache by then, so a retry downloads only what is missing.
PIP_ATTEMPTS=3
pip_install() {
  local attempt
  for ((attempt = 1; attempt <= PIP_ATTEMPTS; attempt++)); do
    if "$VENV/bin/python" -m pip install -q "$@"; then
      return 0
    fi
    if [ "$attempt" -lt "$PIP_ATTEMPTS" ]; then
      log "pip install failed (attempt $attempt of $PIP_ATTEMPTS); trying again in 30 s"
      sleep 30
    fi
  done
  echo "pip install failed $PIP_ATTEMPTS times: $*" >&2
  return 1
}

# setup_python [EXTRAS]: the package with the given extras (default: all of them, for the tests).
setup_python() {
  local extras="${1:-test,learn,grid,sb3,rllib}"
  log "Python environment in $VENV: the package with [$extras]"
  if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
  fi
  pip_install --upgrade pip
  # --resume-retries (pip 25.1 and later, hence after the upgrade): pip resumes a broken download
  # itself before the whole install is tried again.
  # The package as a user installs it (pyproject.toml): scikit-build-core builds the server into
  # it. Not editable, so the tests run against what is installed; build-py/ keeps the build, so
  # installing again after a change rebuilds only what changed.
  pip_install --resume-retries 20 \
    --config-settings=cmake.define.ATCSIM_X86_LEVEL="${ATCSIM_X86_LEVEL:-auto}" \
    "$ROOT[$extras]"
}

# build_cpp [BUILD_TYPE [DIR [TARGET...]]]: configures and builds (every target by default),
# adding the CMake options in the array BUILD_CPP_OPTIONS when the caller sets it.
build_cpp() {
  local build_type="${1:-Release}" dir="${2:-$BUILD_DIR}"
  shift $(($# < 2 ? $# : 2))
  local options=(${BUILD_CPP_OPTIONS[@]+"${BUILD_CPP_OPTIONS[@]}"})
  log "building C++ ($build_type${options[*]:+ ${options[*]}}) in $dir${*:+: $*}"
  # ATCSIM_X86_LEVEL: auto (AVX2 where this machine has it), none (portable), v2, v3.
  cmake -S "$ROOT" -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE="$build_type" \
    -DATCSIM_X86_LEVEL="${ATCSIM_X86_LEVEL:-auto}" "${options[@]}" >/dev/null
  if [ "$#" -gt 0 ]; then
    cmake --build "$dir" -j "$(nproc)" --target "$@"
  else
    cmake --build "$dir" -j "$(nproc)"
  fi
}
