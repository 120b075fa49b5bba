#!/usr/bin/env bash
# Installs every Debian 12 package that orthosim's build, tests, benchmarks and demo need.
# Idempotent and non-interactive: asks dpkg first and runs apt-get (with one `apt-get update`)
# only when something is missing. Runs as root, or through sudo when it is available.
set -euo pipefail

packages=(
  build-essential cmake pkg-config git
  libeigen3-dev          # linear algebra, SVD, LM
  libcli11-dev           # command line
  nlohmann-json3-dev     # JSON in and out
  libtbb-dev             # parallel loops (Monte Carlo, ROM maps)
  libfmt-dev             # formatting
  libgtest-dev libgmock-dev  # tests
  libbenchmark-dev       # make bench
  libopenvdb-dev libboost-iostreams-dev  # level sets: phantoms, resection volumes
  libopen3d-dev          # Open3D: ball pivoting (seed resection), peer ICP in benchmarks
  libfcl-dev             # peer collision library in benchmarks
  chromium               # the report's browser test (headless screenshot of report.html)
)
# Packages only one target needs (make fuzz: clang libclang-rt-14-dev) come through here, so that
# `make test` on a clean machine does not download a second compiler.
if [ -n "${ORTHOSIM_EXTRA_PACKAGES:-}" ]; then
  # shellcheck disable=SC2206
  packages+=(${ORTHOSIM_EXTRA_PACKAGES})
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} Debian packages present"
  exit 0
fi

sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then sudo_cmd=(sudo); else
    echo "install-deps: missing packages ${missing[*]} and not root (no sudo)" >&2; exit 1
  fi
fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
