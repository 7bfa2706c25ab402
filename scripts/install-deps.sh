#!/usr/bin/env bash
# The one list of Debian packages kinetrace needs to build, test and run its demo.
# Idempotent: installs only what is missing. As non-root it prints the exact command and
# exits non-zero. Used by `make deps` (and so by `make test`, `make demo` and CI).
set -euo pipefail

PACKAGES=(
  build-essential
  cmake
  pkg-config
  clang
  libclang-rt-14-dev
  clang-format
  libeigen3-dev
  libcli11-dev
  libtomlplusplus-dev
  nlohmann-json3-dev
  libgtest-dev
  libgmock-dev
  libbenchmark-dev
  libceres-dev
  libgoogle-glog-dev   # apps/ initialise glog (Ceres logs through it)
  libpugixml-dev
  libopencv-dev
  libopencv-contrib-dev
  libapriltag-dev
  ffmpeg
  libavutil-dev        # vision/ counts FFmpeg's decoding errors through its log callback
  libavcodec-dev       # vision/ encodes H.264 / H.265 footage at a chosen bitrate (libx264, libx265)
  libavformat-dev      # ... into mp4 files
  # report/: npm installs uPlot at build time; the report test loads the page in Chromium.
  nodejs
  npm
  chromium
)

# Only for the comparison scripts in bench/ (`scripts/install-deps.sh --bench`).
BENCH_PACKAGES=(
  python3-numpy
  python3-scipy
  time                 # /usr/bin/time -v for bench/pipeline.sh (peak memory)
)

if [[ "${1:-}" == "--bench" ]]; then
  PACKAGES+=("${BENCH_PACKAGES[@]}")
  shift
fi

if [[ "${1:-}" == "--list" ]]; then
  printf '%s\n' "${PACKAGES[@]}"
  exit 0
fi

missing=()
for p in "${PACKAGES[@]}"; do
  # A Node.js from another source (NodeSource's nodejs) bundles npm and conflicts with Debian's
  # npm package: an npm already on PATH counts as present.
  if [[ "$p" == "npm" ]] && command -v npm > /dev/null; then continue; fi
  status=$(dpkg-query -W -f='${db:Status-Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "installed" ]] || missing+=("$p")
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

cmd="apt-get install -y --no-install-recommends ${missing[*]}"
if [[ $(id -u) -ne 0 ]]; then
  echo "install-deps: missing packages: ${missing[*]}" >&2
  echo "install-deps: run as root:" >&2
  echo "  apt-get update && $cmd" >&2
  exit 1
fi

echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
# shellcheck disable=SC2086
apt-get install -y -qq --no-install-recommends "${missing[@]}"
