#!/usr/bin/env bash
# Installs the Debian 12 packages advice-blocks needs, builds it into build/, and fetches and
# verifies the corpus into ./data when the program would find none ($BLOCKS_DATA, ./data,
# ../shared/data/bisk2016; tools/scripts/fetch_data.sh says what to download by hand when offline).
# Usage: tools/scripts/setup.sh            what building and running need (no test framework, no
#                                          browser, no services); builds without the tests
#        tools/scripts/setup.sh --tests    also what the tests need (GoogleTest, pytest, Chromium and
#                                          its driver, Selenium, GNU parallel, Slurm and munge) and
#                                          builds the tests
# Run as root or with sudo available. BLOCKS_CMAKE_ARGS: more options for cmake's configure step.
set -euo pipefail
cd "$(dirname "$0")/../.."
tests=0
case "${1:-}" in
  "") ;;
  --tests) tests=1 ;;
  *) echo "usage: tools/scripts/setup.sh [--tests]" >&2; exit 2 ;;
esac
PACKAGES=(build-essential cmake ninja-build pkg-config libbullet-dev libeigen3-dev libosmesa6-dev libpng-dev libgif-dev
          nlohmann-json3-dev libcli11-dev zlib1g-dev libssl-dev libfreetype-dev fonts-dejavu-core
          pybind11-dev python3-dev python3-numpy libcpp-httplib-dev curl ca-certificates)
TEST_PACKAGES=(libgtest-dev python3-pytest chromium chromium-driver python3-selenium
               python3-venv python3-pip python3-setuptools python3-wheel  # `pip install .` (its test)
               parallel slurm-wlm munge)  # the plan drivers' tests (tools/drivers/)
[ "$tests" = 1 ] && PACKAGES+=("${TEST_PACKAGES[@]}")
missing=()
for p in "${PACKAGES[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y "${missing[@]}"
fi
# Ninja compiles a target's files while the libraries it links are still building, which Make does
# not (a build from nothing about 5% faster on 2 cores); a build/ folder made before keeps its generator.
configure=(-DCMAKE_BUILD_TYPE=Release)
if [ -f build/CMakeCache.txt ]; then
  # A build/ made before keeps its generator, and its tests unless --tests asks for them.
  [ "$tests" = 1 ] && configure+=(-DBLOCKS_BUILD_TESTS=ON)
else
  configure+=(-G Ninja)
  if [ "$tests" = 1 ]; then configure+=(-DBLOCKS_BUILD_TESTS=ON); else configure+=(-DBLOCKS_BUILD_TESTS=OFF); fi
fi
# shellcheck disable=SC2086  # BLOCKS_CMAKE_ARGS is a list of options
cmake -S . -B build "${configure[@]}" ${BLOCKS_CMAKE_ARGS:-}
cmake --build build -j"$(nproc)"
have_data=""
for d in "${BLOCKS_DATA:-}" data ../shared/data/bisk2016; do
  if [ -n "$d" ] && [ -f "$d/trainset_blank.json.gz" ]; then have_data="$d"; break; fi
done
if [ -z "$have_data" ]; then
  echo "no corpus found (\$BLOCKS_DATA, ./data, ../shared/data/bisk2016): fetching it into ./data"
  tools/scripts/fetch_data.sh data
fi
