#!/usr/bin/env bash
# Installs the Debian 12 packages advice-blocks needs, builds it into build/, and fetches and
# verifies the corpus into ./data when the program would find none ($BLOCKS_DATA, ./data,
# ../shared/data/bisk2016; tools/fetch_data.sh says what to download by hand when offline).
# Usage: tools/setup.sh            (run as root or with sudo available)
set -euo pipefail
cd "$(dirname "$0")/.."
PACKAGES=(build-essential cmake ninja-build pkg-config libbullet-dev libeigen3-dev libosmesa6-dev libpng-dev libgif-dev
          libgtest-dev nlohmann-json3-dev libcli11-dev zlib1g-dev libssl-dev libfreetype-dev fonts-dejavu-core
          pybind11-dev python3-dev python3-numpy python3-pytest
          libcpp-httplib-dev chromium chromium-driver python3-selenium
          parallel slurm-wlm munge  # the plan drivers' tests (tools/parallel/, tools/slurm/)
          curl ca-certificates)
missing=()
for p in "${PACKAGES[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y "${missing[@]}"
fi
# Ninja compiles a target's files while the libraries it links are still building, which Make does
# not (a build from nothing about 5% faster on 2 cores); a build/ folder made before keeps its generator.
generator=(-G Ninja)
[ -f build/CMakeCache.txt ] && generator=()
cmake -S . -B build "${generator[@]}" -DCMAKE_BUILD_TYPE=Release ${BLOCKS_CMAKE_ARGS:-}
cmake --build build -j"$(nproc)"
have_data=""
for d in "${BLOCKS_DATA:-}" data ../shared/data/bisk2016; do
  if [ -n "$d" ] && [ -f "$d/trainset_blank.json.gz" ]; then have_data="$d"; break; fi
done
if [ -z "$have_data" ]; then
  echo "no corpus found (\$BLOCKS_DATA, ./data, ../shared/data/bisk2016): fetching it into ./data"
  tools/fetch_data.sh data
fi
